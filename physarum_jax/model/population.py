"""Population adaptation (6.3): division every N steps, removal every M steps.

Window counts include the agent's own cell.  Division: an agent that moved this step and
has ``division_min..division_max`` agents in its 9x9 window puts a child in a uniformly
chosen empty passable cell of its 3x3 neighbourhood, with a random heading; parents that
choose the same cell are resolved by the step's claim rule.  Children are ranked by their
cell's lattice order, which no re-packing of slots changes: the k-th child takes id
``next_id + k`` and the k-th free slot; a child with no free slot left is not made and
increments ``overflow``.  All random numbers are keyed by agent ids (rng.py).
Removal: an agent survives iff its 9x9 count is in ``removal_min..removal_max``.
"""
from jax import lax
import jax.numpy as jnp
import numpy as np

from .field import pad, window_count, window_reduce
from .motion import CLAIMS, cell_of
from .rng import ID_LIMIT, NO_PRIORITY, agent_bits, priorities, random_directions, streams, to_uniform
from .state import Agents

# The 8 neighbours (dx, dy) of the 3x3 neighbourhood, bit k of a neighbour mask is NEIGHBOURS[k].
NEIGHBOURS = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)], np.int32)
# KTH_BIT[m, r]: index of the r-th set bit of the 8-bit mask m (0 where there is none).
KTH_BIT = np.zeros((256, 8), np.int32)
for _m in range(256):
    _bits = [k for k in range(8) if _m >> k & 1]
    KTH_BIT[_m, :len(_bits)] = _bits


def at_cells(lattice, sliced, x, cells):
    """A window reduction of the (H, W) ``x`` read at the flat ``cells`` (C,): ``lattice(x)``
    (separable passes over every cell: field.window_sum, or ``reduce_window`` for minima) or,
    with agents fewer than a fifth of the cells (about 2 / k), ``sliced(x)``, the same
    reduction as shifted slices, which XLA:CPU fuses into the gather: k * k cells per agent
    against 2k per cell of the whole lattice.  Exact either
    way (integer sums and minima)."""
    return (lattice if 5 * cells.shape[-1] > x.size else sliced)(x).reshape(-1)[cells]


def counts_at(occ, cells, k, own=None):
    """(C,) float32 agents in the k x k window around each flat cell (``own``: the step's fusion
    boundary, for the count over the whole lattice, field.window_sum)."""
    return at_cells(lambda o: window_count(o, k, own=own), lambda o: window_count(o, k, sliced=True), occ, cells)


WORD = 32   # mask entries packed per uint32 word by running_count


def running_count(mask):
    """(n,) int32: how many of ``mask``'s (n,) entries up to and including each are True.

    How (speed only; docs/performance.md, *How the stages are made fast*): the mask packed into 32-bit words,
    whose popcounts' running sum (n / 32 entries) gives each word's start, plus the popcount
    of the word's bits up to the entry.  XLA:CPU ran ``jnp.cumsum`` (a ``reduce_window`` the
    length of the array) and ``lax.associative_scan`` at 4-6 ns per entry, this at 0.7-1.1
    (52,000 entries: 36 against 265 and 290 us), and the scan's levels were hundreds of HLO
    instructions per use, which each program load parses.  Exact (integers)."""
    n = mask.shape[0]
    m = -(-n // WORD)
    j = jnp.arange(WORD, dtype=jnp.uint32)
    bits = jnp.pad(mask, (0, m * WORD - n)).reshape(m, WORD).astype(jnp.uint32)
    words = jnp.sum(bits << j, axis=1, dtype=jnp.uint32)   # distinct bits: the sum is their OR
    per_word = lax.population_count(words).astype(jnp.int32)
    before = jnp.cumsum(per_word) - per_word
    within = lax.population_count(words[:, None] & (jnp.uint32(0xFFFFFFFF) >> (WORD - 1 - j))).astype(jnp.int32)
    return (before[:, None] + within).reshape(-1)[:n]


def first_true(mask, size, fill):
    """``jnp.nonzero(mask, size=size, fill_value=fill)[0]`` ((size,) int32: the indices of the
    first ``size`` True entries in order, then ``fill``), by :func:`running_count` and one
    scatter (jnp.nonzero makes two cumsums and a bincount)."""
    n = mask.shape[0]
    at = jnp.where(mask, running_count(mask) - 1, size)
    return jnp.full(size, fill, jnp.int32).at[at].set(jnp.arange(n, dtype=jnp.int32), mode="drop")


def set_cells(occ, cells, where, value):
    """``occ`` with the flat ``cells`` (C,) set to ``value`` where ``where``: a scatter in place,
    not a lattice-sized mask."""
    h, w = occ.shape
    return occ.reshape(-1).at[jnp.where(where, cells, h * w)].set(value, mode="drop").reshape(h, w)


def empty_neighbour_masks(occ, passable):
    """(H, W) int32: bit k set where neighbour NEIGHBOURS[k] is on the lattice, passable and empty."""
    empty = pad(passable & ~occ, 1)
    h, w = occ.shape
    m = jnp.zeros((h, w), jnp.int32)
    for k, (dx, dy) in enumerate(NEIGHBOURS):
        m = m | (empty[1 + dy:1 + dy + h, 1 + dx:1 + dx + w].astype(jnp.int32) << k)
    return m


def pick_empty_neighbour(cells, occ, passable, u):
    """For each agent, a uniformly random empty passable neighbour cell, given uniforms ``u``.
    Returns (flat cell (C,), found (C,))."""
    w = occ.shape[1]
    m = empty_neighbour_masks(occ, passable).reshape(-1)[cells]
    n = lax.population_count(m)
    r = jnp.minimum((u * n).astype(jnp.int32), 7)
    k = jnp.asarray(KTH_BIT)[m, r]
    off = jnp.asarray(NEIGHBOURS[:, 1] * w + NEIGHBOURS[:, 0])
    return cells + off[k], n > 0


def one_pass_if(need, f, value):
    """``f()`` where ``need`` (a bool scalar), else ``value``: a while loop of at most one pass.
    Under vmap it runs ``f`` only if some run of the batch needs it (a ``cond`` on a batched
    predicate becomes a select that runs both branches), as the removal's loops do."""
    return lax.while_loop(lambda c: c[1], lambda c: (f(), jnp.zeros((), bool)), (value, need))[0]


def range_scale(params, room, cells):
    """(C,) float32: the factor of each agent's division and removal ranges, ``1 - s + s * room``
    at its cell (``s``: Params.adapt_free_share; ``room``: Geometry.room).  Exactly 1 with
    ``s = 0``, so Jones's thresholds stay bit for bit."""
    s = params.adapt_free_share
    return (1.0 - s) + s * room.reshape(-1)[cells]


def adapt_stage(*, step, agents, next_id, occ, passable, room, params, draws, window, claim, removal, own=None):
    """The step's population adaptation: division every ``division_interval`` steps, then
    removal every ``removal_interval`` (in the sequential order with ``removal="sequential"``,
    from ``draws.removal``).  Returns (agents, next_id, occ, n_lost); an agent removed on the
    step it moved no longer counts as a mover.  ``room``: Geometry.room, for the ranges
    (:func:`range_scale`).  ``own``: the step's fusion boundary, for the window counts over
    the whole lattice (field.window_sum)."""
    def div(a):
        agents, next_id, occ = a
        agents, next_id, occ, lost = divide(agents=agents, next_id=next_id, occ=occ, passable=passable,
                                            room=room, params=params, draws=draws, window=window, claim=claim,
                                            own=own)
        return (agents, next_id, occ), lost

    (agents, next_id, occ), lost = lax.cond(step % params.division_interval == 0, div,
                                            lambda a: (a, jnp.int32(0)), (agents, next_id, occ))
    order = (lambda: priorities(draws.removal, agents.ids)) if removal == "sequential" else (lambda: None)
    alive, occ = lax.cond(step % params.removal_interval == 0,
                          lambda a: remove(agents.pos, a[0], a[1], params, window, order(), own=own, room=room),
                          lambda a: a,
                          (agents.alive, occ))
    return agents.replace(alive=alive, moved=agents.moved & alive), next_id, occ, lost


def divide(*, agents, next_id, occ, passable, params, draws, window, claim, own=None, room=None):
    """Division test (random numbers from ``draws.div_*`` keyed by the parents' ids).  Returns
    (agents, next_id, occ, n_lost).  ``room``: Geometry.room, where the ranges scale with it
    (:func:`range_scale`).  ``own``: see :func:`counts_at`."""
    pos, ids, alive, moved = agents.pos, agents.ids, agents.alive, agents.moved
    cells = cell_of(pos, occ.shape[1])
    n = counts_at(occ, cells, window, own)
    f = 1.0 if room is None else range_scale(params, room, cells)
    want = alive & moved & (n >= params.division_min * f) & (n <= params.division_max * f)
    target, found = pick_empty_neighbour(cells, occ, passable, to_uniform(agent_bits(draws.div_pick, ids)))
    contend = want & found
    # Most division steps of a shrinking blob have no parent (most of Fig. 1's): then the rest
    # changes nothing, and its claim, ranks and slot search are not run.
    return one_pass_if(jnp.any(contend), lambda: _make_children(agents, next_id, occ, target, contend, draws, claim),
                       (agents, next_id, occ, jnp.int32(0)))


def _make_children(agents, next_id, occ, target, contend, draws, claim):
    """:func:`divide` on from its contending parents and their target cells."""
    pos, heading, ids, alive, moved = agents.pos, agents.heading, agents.ids, agents.alive, agents.moved
    h, w = occ.shape
    cap = alive.shape[0]
    won, claimed = CLAIMS[claim](target, priorities(draws.div_claim, ids), contend, h * w)
    # ``claimed`` is exactly the children's cells, so its running count ranks them in lattice order.
    rank = (running_count(claimed) - 1)[target]
    free = first_true(~alive, cap, cap)
    n_free = jnp.sum(~alive, dtype=jnp.int32)
    placed = won & (rank < n_free)
    n_won = jnp.sum(won, dtype=jnp.int32)
    n_made = jnp.minimum(n_won, n_free)
    slot = jnp.where(placed, free[jnp.clip(rank, 0, cap - 1)], cap)
    bits = streams(draws.div_child, ids, 3)
    u = to_uniform(bits[:2])
    child = jnp.stack([(target % w) + u[0], (target // w) + u[1]]).astype(jnp.float32)
    child_id = (next_id + rank.astype(jnp.uint32)) % ID_LIMIT
    pos = pos.at[:, slot].set(child, mode="drop")
    heading = heading.at[:, slot].set(random_directions(bits[2]), mode="drop")
    ids = ids.at[slot].set(child_id, mode="drop")
    alive = alive.at[slot].set(True, mode="drop")
    moved = moved.at[slot].set(False, mode="drop")
    occ = set_cells(occ, target, placed, True)
    next_id = (next_id + n_made.astype(jnp.uint32)) % ID_LIMIT
    return Agents(pos=pos, heading=heading, ids=ids, alive=alive, moved=moved), next_id, occ, n_won - n_made


def window_min(grid, k, sliced=False):
    """(H, W) uint32: least value in the k x k window around each cell (off-lattice: max), by
    separable ``reduce_window`` (faster on the whole lattice) or ``sliced`` (field.window_reduce)."""
    if sliced:
        return window_reduce(grid, k, jnp.minimum, NO_PRIORITY)
    r = k // 2
    top = NO_PRIORITY
    rows = lax.reduce_window(grid, top, lax.min, (k, 1), (1, 1), ((r, r), (0, 0)))   # separable
    return lax.reduce_window(rows, top, lax.min, (1, k), (1, 1), ((0, 0), (r, r)))


def waiting_slots(capacity):
    """Ours, speed only: the buffer sizes, smallest first, in which the sequential removal
    judges the agents over the removal limit among themselves (:func:`remove`).  Few agents
    ever wait (at most 69 in Fig. 1 and 151 in Fig. 7 after any step, of thousands; at most
    88 of 70,000 in the first 600 steps of the benchmark's case (a); docs/performance.md), so
    their rounds need not touch the lattice or every slot.  A round costs the square of its
    buffer, so the waiting agents take the smallest buffer that holds them; a test with more
    runs on every slot, with the same result."""
    return tuple(sorted({min(capacity, 128), min(capacity, max(256, capacity // 64))}))


def remove(pos, alive, occ, params, window, prio=None, slots=None, own=None, room=None):
    """Removal test.  Returns (alive, occ).  An agent survives iff its window count is in
    ``removal_min..removal_max`` (each times :func:`range_scale` at its cell, given ``room``).

    ``prio=None``: every agent is judged on the occupancy at the start of the test, at once.
    With ``prio`` ((C,) distinct uint32), agents are judged one at a time in priority order,
    as in Jones's sequential update, where an agent removed earlier no longer counts for
    those judged after it: in rounds, each agent still over the limit that holds the least
    priority among such agents in its window is removed, then the counts are taken again;
    an agent whose count has fallen within the limit keeps its place.  This equals the
    one-at-a-time result in that order when ``removal_min <= 1`` (a count only falls during
    the test, and never below the agent itself), so only agents over ``removal_max`` wait.

    ``slots`` (static; default :func:`waiting_slots`): an int or ascending buffer sizes.  When
    no more agents wait than the largest, the rounds run among those agents alone, in the
    smallest buffer that holds them; otherwise on every slot.  The result is the same.
    ``own``: see :func:`counts_at`."""
    cells = cell_of(pos, occ.shape[1])

    def out(c, f):
        return (c < params.removal_min * f) | (c > params.removal_max * f)
    if prio is None:
        # Decided per cell (one agent per occupied cell), so the occupancy update is elementwise.
        n = window_count(occ, window, own=own)
        keep = ~out(n, 1.0 if room is None else (1.0 - params.adapt_free_share) + params.adapt_free_share * room)
        return alive & keep.reshape(-1)[cells], occ & keep
    scale = jnp.ones(cells.shape, jnp.float32) if room is None else range_scale(params, room, cells)
    cap = alive.shape[0]
    tiers = waiting_slots(cap) if slots is None else tuple(sorted({min(k, cap) for k in np.atleast_1d(slots)}))
    count = counts_at(occ, cells, window, own)
    waiting = alive & out(count, scale)
    fits = jnp.sum(waiting, dtype=jnp.int32) <= tiers[-1]
    alive, occ = _remove_buffered(alive, occ, cells, prio, count, scale, waiting, fits, tiers, window, out)
    return _remove_everywhere(alive, occ, cells, prio, scale, waiting & ~fits, window, own, out)


def _remove_buffered(alive, occ, cells, prio, count, scale, waiting, fits, tiers, window, out):
    """:func:`remove`'s rounds among the few waiting agents themselves, where they fit the
    largest buffer (``fits``).  Only waiting agents are removed, so a waiting agent's count
    falls by the removed agents in its window, and the rival it must outrank is a waiting agent
    in its window: (K, K) reductions over the K buffered agents, exact in integers, with no
    lattice pass.  Each buffer's first entries are the smaller buffers'.  Every loop is a while
    loop, so under vmap a batch runs a larger buffer only if one of its runs needs it."""
    w = occ.shape[1]
    top, cap = NO_PRIORITY, alive.shape[0]
    n_wait = jnp.sum(waiting, dtype=jnp.int32)
    buffered = first_true(waiting & fits, tiers[-1], cap)
    at = jnp.minimum(buffered, cap - 1)
    buf_cells, buf_prio, buf_count, buf_scale = cells[at], prio[at], count[at], scale[at]

    def judge(k, run):
        """(k,) bool: which of the first ``k`` buffered agents go, where ``run``."""
        def rounds():
            sel_cells, sel_prio = buf_cells[:k], buf_prio[:k]
            r, x, y = window // 2, sel_cells % w, sel_cells // w
            near = (jnp.abs(x[:, None] - x[None, :]) <= r) & (jnp.abs(y[:, None] - y[None, :]) <= r)

            def few(c):
                wait, gone, count = c
                least = jnp.min(jnp.where(near & wait[None, :], sel_prio[None, :], top), axis=1)
                first = wait & (least == sel_prio)
                count = count - jnp.sum(near & first[None, :], axis=1, dtype=jnp.int32).astype(count.dtype)
                return wait & ~first & out(count, buf_scale[:k]), gone | first, count

            init = ((buffered[:k] < cap) & run, jnp.zeros(k, bool), buf_count[:k])
            return lax.while_loop(lambda c: jnp.any(c[0]), few, init)[1]

        # The buffer's (K, K) window test is built only where a run uses this buffer.
        return one_pass_if(run & (buffered[0] < cap), rounds, jnp.zeros(k, bool))

    gone, below = jnp.zeros(tiers[-1], bool), 0
    for k in tiers:
        gone = gone | jnp.pad(judge(k, (n_wait > below) & (n_wait <= k)), (0, tiers[-1] - k))
        below = k
    alive = alive.at[jnp.where(gone, buffered, cap)].set(False, mode="drop")
    return alive, set_cells(occ, buf_cells, gone, False)


def _remove_everywhere(alive, occ, cells, prio, scale, wait, window, own, out):
    """:func:`remove`'s rounds on every slot, where more agents wait than the largest buffer
    holds (``wait``: those agents; none otherwise, and the loop does not run)."""
    h, w = occ.shape
    top = NO_PRIORITY

    def every(c):
        alive, occ, wait = c
        grid = jnp.full(h * w + 1, top, jnp.uint32).at[jnp.where(wait, cells, h * w)].set(prio)[:-1]
        least = at_cells(lambda g: window_min(g, window), lambda g: window_min(g, window, sliced=True),
                         grid.reshape(h, w), cells)
        first = wait & (least == prio)
        alive = alive & ~first
        occ = set_cells(occ, cells, first, False)
        return alive, occ, wait & ~first & out(counts_at(occ, cells, window, own), scale)

    alive, occ, _ = lax.while_loop(lambda c: jnp.any(c[2]), every, (alive, occ, wait))
    return alive, occ
