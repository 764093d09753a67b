"""Motor stage (6.1): propose one step forward, resolve collisions by claim, move.

A proposal fails into a wall, off the lattice, or into a cell occupied at the start of the
step.  Among agents proposing the same empty cell exactly one wins: the least priority.
Priorities are distinct per step (see rng.py), so "least" is a strict, random order.
A move that stays inside the agent's own cell (possible with float positions) takes part in
the claim unopposed: no other agent can propose an occupied cell, so it always wins.  Every
claim kernel also returns the (H*W,) bool grid of claimed cells, which are exactly the cells
entered by this step's movers (one each): the deposit is read from it, no scatter needed.
Positions and headings are (2, C): row 0 x, row 1 y.
"""
import functools

from jax import lax
import jax.numpy as jnp

from .rng import NO_PRIORITY, agent_bits, priorities, random_directions


def claim_sort(cells, prio, contend, n_cells, *, packed=None):
    """Sort-and-claim (the reference): sort proposals by (target cell, priority); the first of
    each run of equal targets wins.  Returns ((C,) bool winners, (n_cells,) bool claimed cells).

    ``packed`` (default: whenever it fits 32 bits): sort one uint32 key, target * C + the
    priority's rank among the C priorities, instead of the (target, priority, index) triple.
    The order is the same (contenders' priorities are distinct); XLA:CPU sorts one operand
    about 7x faster than three with a two-key comparator."""
    c = cells.shape[0]
    target = jnp.where(contend, cells, n_cells)
    if packed is None:
        packed = (n_cells + 1) * c <= 2 ** 32
    if packed:
        # Distinct among contenders (live ids are distinct); a dead slot's junk id may repeat
        # one of them, so only contenders are entered in the inverse.
        rank = jnp.searchsorted(lax.sort(prio), prio).astype(jnp.uint32)
        slot_of_rank = jnp.zeros(c, jnp.int32).at[jnp.where(contend, rank, c)].set(
            jnp.arange(c, dtype=jnp.int32), mode="drop")
        sk = lax.sort(target.astype(jnp.uint32) * jnp.uint32(c) + rank)
        cell = (sk // jnp.uint32(c)).astype(jnp.int32)
        si = slot_of_rank[sk % jnp.uint32(c)]
    else:
        cell, _, si = lax.sort((target.astype(jnp.int32), prio, jnp.arange(c, dtype=jnp.int32)), num_keys=2)
    first = jnp.concatenate([jnp.ones(1, bool), cell[1:] != cell[:-1]]) & (cell < n_cells)
    claimed = jnp.zeros(n_cells, bool).at[jnp.where(first, cell, n_cells)].set(True, mode="drop")
    return jnp.zeros(c, bool).at[jnp.where(first, si, c)].set(True, mode="drop"), claimed


def scatter_min(cells, prio, contend, grid):
    """One scatter-min claim into ``grid`` ((n_cells,) uint32: each cell holds the least
    priority proposed to it, NO_PRIORITY where none was).  Non-contenders are dropped from the
    scatter (an index past the end), which on XLA:CPU costs about half of sending them all to
    one spare cell.  ``cells`` must be on the lattice.  Returns ((C,) bool winners, grid)."""
    grid = grid.at[jnp.where(contend, cells, grid.shape[0])].min(prio, mode="drop")
    return contend & (grid[cells] == prio), grid


def claim_scatter(cells, prio, contend, n_cells):
    """The same rule by scatter-min: each cell keeps the least priority proposed to it; a cell
    is claimed iff that is not the fill value, which no priority equals (rng.priorities)."""
    won, grid = scatter_min(cells, prio, contend, jnp.full(n_cells, NO_PRIORITY, jnp.uint32))
    return won, grid != NO_PRIORITY


CLAIMS = {"sort": claim_sort, "scatter": claim_scatter}


class ClaimRecord:
    """The cells claimed so far in one motor stage, across its claim rounds.

    With scatter-min one (n,) uint32 grid serves every round: a later round's contenders
    only propose cells no earlier round claimed (a claimed cell was entered, and no agent
    retries an entered cell), and those still hold the fill value, so scatter-min there is a
    fresh claim.  This saves a lattice fill, compare and union per round, which cost more than
    the round's scatter itself once the blob has shrunk to a few agents per hundred cells.  With
    sort-and-claim the record is the union of each round's claimed cells."""

    def __init__(self, claim, n):
        self.claim, self.n = claim, n
        self.grid = jnp.full(n, NO_PRIORITY, jnp.uint32) if claim == "scatter" else jnp.zeros(n, bool)

    def add(self, cells, prio, contend):
        """Claim for this round's contenders; returns their (C,) bool winners."""
        if self.claim == "scatter":
            won, self.grid = scatter_min(cells, prio, contend, self.grid)
        else:
            won, got = CLAIMS[self.claim](cells, prio, contend, self.n)
            self.grid = self.grid | got
        return won

    @property
    def entered(self):
        """(n,) bool: the cells claimed so far (one mover entered each)."""
        return self.grid != NO_PRIORITY if self.claim == "scatter" else self.grid

    def entered_at(self, cells):
        """(C,) bool: whether each of ``cells`` has been claimed so far (a gather, no lattice pass)."""
        return self.grid[cells] != NO_PRIORITY if self.claim == "scatter" else self.grid[cells]


def cell_xy(pos):
    """Integer cell coordinates (cx, cy), each (C,) int32, of (2, C) positions."""
    return jnp.floor(pos[0]).astype(jnp.int32), jnp.floor(pos[1]).astype(jnp.int32)


def cell_of(pos, width):
    """Flat cell index (C,) int32 of (2, C) positions."""
    cx, cy = cell_xy(pos)
    return cy * width + cx


def propose(pos, heading, step_size, shape):
    """Forward proposals: new positions (2, C) float32, target flat cells (C,) int32 (clamped)
    and whether the target is on the (H, W) lattice (C,) bool."""
    h, w = shape
    new = pos + step_size * heading
    cx, cy = cell_xy(new)
    inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
    cells = jnp.clip(cy, 0, h - 1) * w + jnp.clip(cx, 0, w - 1)
    return new, cells, inside


def motor_stage(*, agents, occ, passable, step_size, draws, claim, rounds, own):
    """The step's motor stage: propose, claim in ``rounds`` (the claim priorities from
    ``draws.claim`` and the agents' ids are the random order), move; agents that could not
    move take a random heading from ``draws.turn``.  Returns (agents, occ, entered).

    ``own(f, *args)`` computes ``f(*args)`` into a buffer of its own (the step's fusion
    boundary, see step.py); the proposals and the random-heading bits go through it."""
    h, w = passable.shape
    proposal = own(functools.partial(propose, shape=(h, w)), agents.pos, agents.heading, step_size)
    turn_bits = own(agent_bits, draws.turn, agents.ids)
    pos, heading, moved, cells, entered = motor(agents.pos, agents.heading, proposal, agents.alive, occ, passable,
                                                priorities(draws.claim, agents.ids), random_directions(turn_bits),
                                                claim, rounds=rounds)
    return agents.replace(pos=pos, heading=heading, moved=moved), occupancy(cells, agents.alive, (h, w)), entered


def motor(pos, heading, proposal, alive, occ, passable, prio, random_heading, claim, *, rounds=1):
    """The motor rule.  Returns (pos, heading, moved, new_cells, entered): ``entered`` is the
    (H, W) bool grid of cells a mover stands in now.

    ``proposal``: :func:`propose` of ``pos`` and ``heading``; ``prio``: (C,) distinct uint32
    from rng.priorities; ``random_heading``: (2, C) unit vectors, the new heading of agents
    that could not move.

    ``rounds`` (static) > 1 lets agents follow into cells vacated during this stage, as in
    Jones's one-at-a-time update, with ``prio`` as that update's random order: in each further
    round, an agent that has not moved and whose target is now empty claims it again if it
    comes after the agent that left it (greater priority).  With enough rounds for the
    longest chain of followers this is the sequential motor stage in priority order.
    """
    h, w = passable.shape
    n = h * w
    top = NO_PRIORITY
    start = cell_of(pos, w)   # each agent's cell at the start of the stage
    new, cells, inside = proposal
    # One gather against "passable and empty at the start of the step"; the agent's cell is
    # occupied, so a move within it is recognised by comparing cells.
    ok = inside & (passable & ~occ).reshape(-1)[cells]
    same = inside & (cells == start)
    record = ClaimRecord(claim, n)
    moved = record.add(cells, prio, alive & (ok | same))
    if rounds > 1:
        reachable = alive & inside & passable.reshape(-1)[cells]
        left_by = jnp.full(n, top, jnp.uint32)
        won = moved & ~same
    for _ in range(1, rounds):
        # Each cell left so far holds its leaver's priority (its place in the order); a cell
        # entered since, or never left, holds the top value, which no priority exceeds.  Both
        # are read at the targets alone: two gathers, where a lattice-wide mask costs more.
        left_by = left_by.at[jnp.where(won, start, n)].set(prio, mode="drop")
        after = jnp.where(record.entered_at(cells), top, left_by[cells])
        retry = reachable & ~moved & (prio > after)
        won = record.add(cells, prio, retry)
        moved = moved | won
    pos = jnp.where(moved, new, pos)
    heading = jnp.where(alive & ~moved, random_heading, heading)
    return pos, heading, moved, jnp.where(moved, cells, start), record.entered.reshape(h, w)


def occupancy(cells, alive, shape):
    """(H, W) bool occupancy grid from flat cells of alive agents."""
    n = shape[0] * shape[1]
    flat = jnp.where(alive, cells, n)
    return jnp.zeros(n, bool).at[flat].set(True, mode="drop").reshape(shape)
