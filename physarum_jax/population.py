"""Population adaptation (6.3): division every N steps, removal every M steps.

Window counts include the agent's own cell.  Division: an agent that moved this step and
has ``division_min..division_max`` agents in its 9x9 window puts a child in a uniformly
chosen empty passable cell of its 3x3 neighbourhood, with a random heading; parents that
choose the same cell are resolved by the step's claim rule.  Children fill free slots in
slot order; a child with no free slot is not made and increments ``overflow``.
Removal: an agent survives iff its 9x9 count is in ``removal_min..removal_max``.
"""
import jax.numpy as jnp

from .field import window_count
from .motion import CLAIMS, cell_of
from .rng import hash_bits, to_uniform

# The 8 neighbours (dx, dy) of the 3x3 neighbourhood.
NEIGHBOURS = jnp.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)], jnp.int32)


def counts_at(occ, cells, k):
    """(C,) float32 agents in the k x k window around each flat cell."""
    return window_count(occ, k).reshape(-1)[cells]


def pick_empty_neighbour(cells, occ, passable, seed):
    """For each agent, a uniformly random empty passable neighbour cell.  Returns (cell (C,), found (C,))."""
    h, w = occ.shape
    c = cells.shape[0]
    x, y = cells % w, cells // w
    nx, ny = x[:, None] + NEIGHBOURS[:, 0], y[:, None] + NEIGHBOURS[:, 1]
    inside = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
    flat = jnp.clip(ny, 0, h - 1) * w + jnp.clip(nx, 0, w - 1)
    empty = inside & passable.reshape(-1)[flat] & ~occ.reshape(-1)[flat]
    score = hash_bits(seed, jnp.arange(c * 8, dtype=jnp.uint32)).reshape(c, 8)
    choice = jnp.argmax(jnp.where(empty, score, 0), axis=1)   # ties only among non-empty (score 0)
    return jnp.take_along_axis(flat, choice[:, None], 1)[:, 0], empty.any(axis=1)


def divide(pos, heading, alive, moved, occ, passable, params, seeds, window, claim):
    """Division test.  Returns (pos, heading, alive, moved, occ, n_lost)."""
    h, w = occ.shape
    cap = alive.shape[0]
    cells = cell_of(pos, w)
    n = counts_at(occ, cells, window)
    want = alive & moved & (n >= params.division_min) & (n <= params.division_max)
    target, found = pick_empty_neighbour(cells, occ, passable, seeds[0])
    contend = want & found
    won = CLAIMS[claim](target, hash_bits(seeds[1], jnp.arange(cap, dtype=jnp.uint32)), contend, h * w)
    rank = jnp.cumsum(won) - 1
    free = jnp.nonzero(~alive, size=cap, fill_value=cap)[0]
    n_free = jnp.sum(~alive)
    placed = won & (rank < n_free)
    slot = jnp.where(placed, free[jnp.clip(rank, 0, cap - 1)], cap)
    u = to_uniform(hash_bits(seeds[2], jnp.arange(3 * cap, dtype=jnp.uint32))).reshape(3, cap)
    child = jnp.stack([(target % w) + u[0], (target // w) + u[1]], -1).astype(jnp.float32)
    pos = pos.at[slot].set(child, mode="drop")
    heading = heading.at[slot].set(u[2] * (2 * jnp.pi), mode="drop")
    alive = alive.at[slot].set(True, mode="drop")
    moved = moved.at[slot].set(False, mode="drop")
    occ = occ.reshape(-1).at[jnp.where(placed, target, h * w)].set(True, mode="drop").reshape(h, w)
    return pos, heading, alive, moved, occ, jnp.sum(won & ~placed).astype(jnp.int32)


def remove(pos, alive, occ, params, window):
    """Removal test.  Returns (alive, occ)."""
    h, w = occ.shape
    cells = cell_of(pos, w)
    n = counts_at(occ, cells, window)
    keep = (n >= params.removal_min) & (n <= params.removal_max)
    dead = alive & ~keep
    occ = occ.reshape(-1).at[jnp.where(dead, cells, h * w)].set(False, mode="drop").reshape(h, w)
    return alive & keep, occ
