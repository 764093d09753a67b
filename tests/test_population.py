"""Division and removal windows on hand-built neighbourhoods."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.model.params import make_params
from physarum_jax.model.population import divide, remove
from physarum_jax.model.state import Agents

P = make_params()


def _agents(cells, w, cap):
    pos = np.zeros((2, cap), np.float32)
    for i, (x, y) in enumerate(cells):
        pos[:, i] = (x + 0.5, y + 0.5)
    alive = np.arange(cap) < len(cells)
    return jnp.asarray(pos), jnp.asarray(alive)


def _occ(cells, shape):
    o = np.zeros(shape, bool)
    for x, y in cells:
        o[y, x] = True
    return jnp.asarray(o)


def test_removal_window():
    shape = (20, 20)
    # A full 9x9 block centred on (10, 10): the centre has 81 in its window, an edge cell fewer.
    cells = [(x, y) for y in range(6, 15) for x in range(6, 15)]
    pos, alive = _agents(cells, 20, 100)
    a, occ = remove(pos, alive, _occ(cells, shape), P, 9)
    a = np.asarray(a)
    dead = [cells[i] for i in range(len(cells)) if not a[i]]
    # survive iff count <= 79: count at (x, y) = (9 - |x-10|) * (9 - |y-10|) clipped; 80+ only at the centre
    want = [(x, y) for x, y in cells if (9 - abs(x - 10)) * (9 - abs(y - 10)) >= 80]
    assert sorted(dead) == sorted(want) == [(10, 10)]
    assert not np.asarray(occ)[10, 10] and np.asarray(occ).sum() == 80


def _divide(pos, heading, alive, moved, occ, passable, seeds, claim, ids=None, full=False):
    """(pos, heading, alive, moved, occ, lost), or with ``full`` also ids and next_id."""
    from physarum_jax.model.rng import Draws
    d = Draws(*([jnp.uint32(0)] * 4), *seeds, jnp.uint32(0))
    cap = alive.shape[0]
    ids = jnp.arange(cap, dtype=jnp.uint32) if ids is None else ids
    agents = Agents(pos=pos, heading=heading, ids=ids, alive=alive, moved=moved)
    a, next_id, occ, lost = divide(agents=agents, next_id=jnp.uint32(100), occ=occ, passable=passable, params=P,
                                   draws=d, window=9, claim=claim)
    if full:
        return a.pos, a.heading, a.ids, next_id, a.alive, a.moved, occ, lost
    return a.pos, a.heading, a.alive, a.moved, occ, lost


def test_division_window_and_placement():
    shape = (30, 30)
    lone = [(5, 5)]                                       # 1 in its window: divides
    crowd = [(x, y) for y in range(18, 22) for x in range(18, 22)]   # 16 in window: does not
    cells = lone + crowd
    cap = 40
    pos, alive = _agents(cells, 30, cap)
    moved = jnp.asarray(np.arange(cap) < len(cells))
    passable = jnp.ones(shape, bool)
    seeds = jnp.array([1, 2, 3], jnp.uint32)
    p2, h2, a2, m2, occ2, lost = _divide(
        pos, jnp.zeros((2, cap)), alive, moved, _occ(cells, shape), passable, seeds, "scatter"
    )
    a2 = np.asarray(a2)
    assert a2.sum() == len(cells) + 1 and int(lost) == 0
    child = np.asarray(p2)[:, len(cells)]
    assert max(abs(np.floor(child[0]) - 5), abs(np.floor(child[1]) - 5)) == 1   # in the 3x3 ring
    assert np.asarray(occ2).sum() == len(cells) + 1 and not np.asarray(m2)[len(cells)]
    # An agent that did not move this step never divides.
    _, _, a3, *_ = _divide(
        pos, jnp.zeros((2, cap)), alive, jnp.zeros(cap, bool), _occ(cells, shape), passable, seeds, "scatter"
    )
    assert np.asarray(a3).sum() == len(cells)


def test_division_overflow_counted():
    shape = (30, 30)
    cells = [(3, 3), (10, 10), (20, 20)]
    pos, alive = _agents(cells, 30, 4)                    # one free slot for three children
    moved = jnp.asarray(np.arange(4) < 3)
    out = _divide(pos, jnp.zeros((2, 4)), alive, moved, _occ(cells, shape), jnp.ones(shape, bool),
                  jnp.array([4, 5, 6], jnp.uint32), "sort")
    assert np.asarray(out[2]).sum() == 4 and int(out[5]) == 2


def test_division_independent_of_slot_order():
    """Children are ranked by their cell, so which children are made (one free slot for three
    here), their ids and the next id do not depend on the slots the parents hold."""
    shape = (30, 30)
    cells = [(3, 3), (10, 10), (20, 20)]
    seeds = jnp.array([4, 5, 6], jnp.uint32)
    outs = []
    for order in ([0, 1, 2], [2, 0, 1]):
        pos, alive = _agents([cells[i] for i in order], 30, 4)
        ids = jnp.asarray(np.array(order + [99], np.uint32))      # each agent keeps its id
        moved = jnp.asarray(np.arange(4) < 3)
        p, _, i, nid, a, _, occ, lost = _divide(pos, jnp.zeros((2, 4)), alive, moved, _occ([cells[k] for k in order],
                                                shape), jnp.ones(shape, bool), seeds, "scatter", ids=ids, full=True)
        a = np.asarray(a)
        outs.append((np.asarray(occ), int(lost), int(nid), sorted(zip(np.asarray(i)[a].tolist(),
                                                                        np.floor(np.asarray(p)[:, a].T).tolist()))))
    assert outs[0][0].tolist() == outs[1][0].tolist() and outs[0][1:] == outs[1][1:]
    assert outs[0][1] == 2 and outs[0][2] == 101                  # one child made, id 100
    child = [c for c in outs[0][3] if c[0] == 100][0][1]
    assert max(abs(child[0] - 3), abs(child[1] - 3)) == 1          # the first in lattice order


def test_division_needs_an_empty_passable_neighbour():
    shape = (10, 10)
    passable = np.zeros(shape, bool)
    passable[5, 5] = True                                 # walled in on all sides
    pos, alive = _agents([(5, 5)], 10, 4)
    out = _divide(pos, jnp.zeros((2, 4)), alive, jnp.asarray([True, False, False, False]), _occ([(5, 5)], shape),
                  jnp.asarray(passable), jnp.array([1, 2, 3], jnp.uint32), "scatter")
    assert np.asarray(out[2]).sum() == 1 and int(out[5]) == 0


def test_division_batched_with_and_without_parents_equals_each_alone():
    """Division skips its claim and placement where no agent would divide (a one-pass while
    loop, population.one_pass_if); under vmap a batch runs them if any run has parents.  A
    batch of a run with parents, one without (nobody moved) and one of a crowd equals each
    run divided alone, leaf for leaf."""
    from physarum_jax.model.rng import Draws
    shape, cap = (30, 30), 40
    lone = [(5, 5), (24, 6)]
    crowd = [(x, y) for y in range(18, 22) for x in range(18, 22)]
    runs = [(lone + crowd, True), (lone + crowd, False), (crowd, True)]
    d = Draws(*([jnp.uint32(0)] * 4), *jnp.array([7, 8, 9], jnp.uint32), jnp.uint32(0))

    def one(pos, alive, moved, occ):
        agents = Agents(pos=pos, heading=jnp.zeros((2, cap)), ids=jnp.arange(cap, dtype=jnp.uint32), alive=alive,
                        moved=moved)
        a, nid, o, lost = divide(agents=agents, next_id=jnp.uint32(100), occ=occ, passable=jnp.ones(shape, bool),
                                 params=P, draws=d, window=9, claim="scatter")
        return a, nid, o, lost

    args = []
    for cells, moved in runs:
        pos, alive = _agents(cells, 30, cap)
        args.append((pos, alive, alive & moved, _occ(cells, shape)))
    alone = [jax.jit(one)(*a) for a in args]
    together = jax.jit(jax.vmap(one))(*[jnp.stack(x) for x in zip(*args)])
    assert [int(np.asarray(r[0].alive).sum()) for r in alone] == [len(lone) + len(crowd) + 2, len(lone) + len(crowd),
                                                                  len(crowd)]
    for b, r in enumerate(alone):
        for x, y in zip(jax.tree_util.tree_leaves(r), jax.tree_util.tree_leaves(together)):
            assert np.array_equal(np.asarray(x), np.asarray(y)[b])


def _dense_block(seed, density, size=30):
    """Agents on a random ``density`` fill of a (size - 6)-square block: many over the limit."""
    from physarum_jax.model.rng import priorities
    rng = np.random.default_rng(seed)
    occ = np.zeros((size, size), bool)
    occ[3:size - 3, 3:size - 3] = rng.random((size - 6, size - 6)) < density
    ys, xs = np.nonzero(occ)
    pos, alive = _agents(list(zip(xs, ys)), size, len(xs) + 5)
    prio = np.asarray(priorities(jnp.uint32(7), jnp.arange(len(xs) + 5, dtype=jnp.uint32)))
    return occ, xs, ys, pos, alive, prio


def _one_at_a_time(occ, xs, ys, alive, prio):
    oc, keep = occ.copy(), np.asarray(alive).copy()
    for i in np.argsort(prio[:len(xs)]):
        x, y = xs[i], ys[i]
        if oc[max(y - 4, 0):y + 5, max(x - 4, 0):x + 5].sum() > 79:
            keep[i], oc[y, x] = False, False
    return keep, oc


@pytest.mark.parametrize("slots", [None, 8, 10_000, (8, 10_000), (10_000, 20_000)])
def test_sequential_order_removal_equals_one_at_a_time(slots):
    """With priorities, removal equals judging agents one at a time in priority order, the
    removed no longer counting (Jones's update); judged all at once, far more go.  Alike
    whether the waiting agents fit a buffer of their own (None: the default, 10_000; the
    larger of two buffers, or the smaller) or not (8: the rounds run on every slot)."""
    occ, xs, ys, pos, alive, prio = _dense_block(0, 0.97)
    n = len(xs)
    a, o = remove(pos, alive, jnp.asarray(occ), P, 9, jnp.asarray(prio), slots=slots)
    keep, oc = _one_at_a_time(occ, xs, ys, alive, prio)
    assert np.array_equal(np.asarray(a), keep) and np.array_equal(np.asarray(o), oc)
    at_once = (~np.asarray(remove(pos, alive, jnp.asarray(occ), P, 9)[0])[:n]).sum()   # = the agents waiting
    assert 0 < (~keep[:n]).sum() < at_once and at_once > 8


@pytest.mark.parametrize("buffers", ["one", "two"])
def test_sequential_removal_under_vmap_mixes_buffers_and_every_slot(buffers):
    """In one vmapped batch of two runs, each gets its own one-at-a-time result: with one
    buffer, a run whose waiting agents fit it and one whose do not (the batch runs both
    loops); with two buffers, a run that fits the smaller and one that needs the larger."""
    runs = [_dense_block(1, 0.97), _dense_block(2, 0.85)]
    cap = max(len(r[1]) for r in runs) + 5
    pad = lambda x: np.concatenate([np.asarray(x), np.zeros(x.shape[:-1] + (cap - x.shape[-1],), x.dtype)], -1)  # noqa: E731
    stack = lambda i: jnp.asarray(np.stack([pad(np.asarray(r[i])) for r in runs]))  # noqa: E731
    occ = jnp.asarray(np.stack([r[0] for r in runs]))
    waiting = [int(((np.asarray(remove(r[3], r[4], jnp.asarray(r[0]), P, 9)[0]) == 0) & np.asarray(r[4])).sum())
               for r in runs]
    middle = (min(waiting) + max(waiting)) // 2
    assert min(waiting) <= middle < max(waiting)
    slots = middle if buffers == "one" else (middle, max(waiting))
    a, o = jax.vmap(lambda p, al, oc, pr: remove(p, al, oc, P, 9, pr, slots=slots))(stack(3), stack(4), occ, stack(5))
    for b, (oc0, xs, ys, _, alive, prio) in enumerate(runs):
        keep, oc = _one_at_a_time(oc0, xs, ys, alive, prio)
        assert np.array_equal(np.asarray(a[b])[:len(keep)], keep) and np.array_equal(np.asarray(o[b]), oc)


@pytest.mark.parametrize("n, size, p", [(1, 1, 0.5), (31, 31, 1.0), (32, 8, 0.5), (33, 33, 1.0), (37, 5, 0.3),
                                        (37, 37, 0.3), (37, 60, 1.0), (64, 64, 0.5), (1000, 16, 0.0),
                                        (1000, 1000, 0.02), (2047, 100, 0.5), (2048, 2048, 0.5),
                                        (5000, 300, 0.9), (52000, 600, 0.01)])
def test_first_true_and_running_count_equal_numpy(n, size, p):
    """The prefix count and index selection (population.running_count, first_true) are
    np.cumsum and np.nonzero(size=, fill_value=) exactly: within a word, across word
    boundaries (32 entries a word), a last word part-filled, none, all and a lattice's worth of
    entries, and too few and too many True entries for ``size``."""
    from physarum_jax.model.population import first_true, running_count
    mask = np.random.default_rng(n + size).random(n) < p
    assert np.array_equal(np.asarray(running_count(jnp.asarray(mask))), np.cumsum(mask))
    want = np.full(size, n, np.int32)
    hits = np.flatnonzero(mask)[:size]
    want[:len(hits)] = hits
    assert np.array_equal(np.asarray(first_true(jnp.asarray(mask), size, n)), want)


@pytest.mark.parametrize("prio", [None, "sequential"])
def test_free_share_ranges_thin_a_corridor_narrower_than_the_window(prio):
    """A corridor 5 px wide filled with agents: no 9x9 window holds more than 45, so with
    Jones's ranges nobody is removed; with the ranges scaled by the window's passable share
    (adapt_free_share = 1) the packed corridor thins, and judged one at a time every survivor's
    count lies within its scaled range; scale 0 is Jones's result bit for bit."""
    from physarum_jax.model.state import window_room
    shape = (15, 40)
    passable = np.zeros(shape, bool)
    passable[5:10, 1:39] = True
    room = jnp.asarray(window_room(passable, 9))
    cells = [(x, y) for y in range(5, 10) for x in range(1, 39)]
    pos, alive = _agents(cells, 40, 256)
    occ = _occ(cells, shape)
    order = None if prio is None else jnp.asarray(np.random.default_rng(0).permutation(256).astype(np.uint32))
    a0, o0 = remove(pos, alive, occ, P, 9, order, room=room)
    ref, oref = remove(pos, alive, occ, P, 9, order)
    assert np.array_equal(a0, ref) and np.array_equal(o0, oref) and np.asarray(a0).sum() == len(cells)
    p1 = make_params(overrides={"adapt_free_share": 1.0})
    a1, o1 = remove(pos, alive, occ, p1, 9, order, room=room)
    a1, o1 = np.asarray(a1), np.asarray(o1)
    assert o1.sum() == a1.sum() < len(cells)
    if prio is None:   # judged at once, every packed window is over its range
        return
    assert a1.sum() > 0
    counts = np.array([o1[max(y - 4, 0):y + 5, max(x - 4, 0):x + 5].sum() for (x, y), k in zip(cells, a1) if k])
    limit = np.array([79 * float(room[y, x]) for (x, y), k in zip(cells, a1) if k])
    assert (counts <= limit + 1e-4).all()
