"""Motor stage: blocked moves, the claim rule, and sort-and-claim == scatter-min."""
import jax
import jax.numpy as jnp
import numpy as np

from physarum_jax.model.motion import claim_scatter, claim_sort, motor, occupancy, propose
from physarum_jax.model.rng import agent_bits, priorities


def test_claims_identical_on_heavy_contention():
    rng = np.random.default_rng(0)
    for trial in range(5):
        n, cells = 5000, 40          # ~125 agents per cell
        target = jnp.asarray(rng.integers(0, cells, n), jnp.int32)
        contend = jnp.asarray(rng.random(n) < 0.8)
        prio = agent_bits(jnp.uint32(trial), jnp.arange(n, dtype=jnp.uint32))
        a, claimed_a = map(np.asarray, claim_sort(target, prio, contend, cells))
        b, claimed_b = map(np.asarray, claim_scatter(target, prio, contend, cells))
        # The triple sort (used where the packed key would not fit 32 bits) agrees too.
        c3, claimed_c = map(np.asarray, claim_sort(target, prio, contend, cells, packed=False))
        assert np.array_equal(a, b) and np.array_equal(claimed_a, claimed_b)
        assert np.array_equal(a, c3) and np.array_equal(claimed_a, claimed_c)
        t, c, p = np.asarray(target), np.asarray(contend), np.asarray(prio)
        # The claimed grid is exactly the set of cells someone proposed (and so won).
        assert np.array_equal(np.flatnonzero(claimed_a), np.unique(t[c]))
        assert np.array_equal(np.sort(t[a]), np.flatnonzero(claimed_a))
        for cell in range(cells):
            who = np.flatnonzero(c & (t == cell))
            if who.size:   # exactly one winner per contested cell: the least priority
                assert a[who].sum() == 1 and a[who[np.argmin(p[who])]]
        assert not a[~c].any()


def test_priorities_distinct_and_uniform():
    p = np.asarray(agent_bits(jnp.uint32(12345), jnp.arange(100000, dtype=jnp.uint32)))
    assert np.unique(p).size == p.size
    assert abs(p.astype(np.float64).mean() / 2**32 - 0.5) < 0.01


def _inv_lowbias32(x):
    """Inverse of rng.lowbias32 (numpy uint32; constants from Wellons' hash-prospector)."""
    x = x ^ (x >> 16)
    x = x * np.uint32(0x43021123)
    x = x ^ (x >> 15) ^ (x >> 30)
    x = x * np.uint32(0x1D69E2A5)
    return x ^ (x >> 16)


def test_priorities_never_the_fill_value():
    from physarum_jax.model.rng import lowbias32
    r = np.random.default_rng(0).integers(0, 2**32, 1000, dtype=np.uint64).astype(np.uint32)
    assert np.array_equal(_inv_lowbias32(np.asarray(lowbias32(jnp.asarray(r)))), r)
    # For each seed, the one agent id that hashes to 2**32 - 1; take a seed where it is small.
    with np.errstate(over="ignore"):
        seeds = np.arange(1_000_000, dtype=np.uint32)
        x = _inv_lowbias32(_inv_lowbias32(np.full_like(seeds, 2**32 - 1)) - seeds) ^ seeds
        idx = x * np.uint32(pow(0x9E3779B9, -1, 2**32))
    seed = int(seeds[np.argmin(idx)])
    n = int(idx.min()) + 10
    ids = jnp.arange(n, dtype=jnp.uint32)
    bits = np.asarray(agent_bits(jnp.uint32(seed), ids))
    assert bits[int(idx.min())] == 2**32 - 1
    p = np.asarray(priorities(jnp.uint32(seed), ids))
    assert (p != 2**32 - 1).all() and np.unique(p).size == n
    assert np.array_equal(p[bits != 2**32 - 1], bits[bits != 2**32 - 1])


def test_tie_break_is_random_not_by_index():
    # Two agents always proposing the same cell: each should win about half of the steps.
    wins = 0
    for s in range(400):
        prio = agent_bits(jax.random.bits(jax.random.key(s), (), jnp.uint32), jnp.arange(2, dtype=jnp.uint32))
        w = np.asarray(claim_scatter(jnp.array([3, 3]), prio, jnp.array([True, True]), 10)[0])
        assert w.sum() == 1
        wins += w[0]
    assert 150 < wins < 250


def _motor(pos, heading, occ_cells, passable, claim="scatter", rounds=1, prio=None):
    pos = jnp.asarray(pos, jnp.float32).T
    heading = jnp.stack([jnp.cos(jnp.asarray(heading)), jnp.sin(jnp.asarray(heading))])
    w = passable.shape[1]
    occ = np.zeros(passable.shape, bool)
    for c in occ_cells:
        occ.flat[c] = True
    prio = jnp.arange(pos.shape[1], dtype=jnp.uint32) if prio is None else jnp.asarray(prio, jnp.uint32)
    alive = jnp.ones(pos.shape[1], bool)
    new_heading = jnp.zeros_like(heading).at[1].set(1.0)      # what blocked agents turn to
    heading = heading.astype(jnp.float32)
    return motor(pos, heading, propose(pos, heading, jnp.float32(1.0), passable.shape), alive, jnp.asarray(occ),
                 jnp.asarray(passable), prio, new_heading, claim, rounds=rounds), w


def test_blocked_moves():
    passable = np.ones((5, 5), bool)
    passable[2, 3] = False                       # a wall east of (2, 2)
    pos = [[2.5, 2.5], [0.5, 0.5], [4.5, 4.5], [1.5, 3.5]]
    heading = [0.0, np.pi, 0.0, -np.pi / 2]      # into wall, off lattice, off lattice, into occupied (1, 2)
    cells = [2 * 5 + 2, 0, 24, 3 * 5 + 1, 2 * 5 + 1]   # agent at (1, 2) is a blocker, not moving
    (p, h, moved, new_cells, entered), _ = _motor(pos, heading, cells, passable)
    assert not np.asarray(moved).any() and not np.asarray(entered).any()
    assert np.allclose(np.asarray(p).T, pos)
    assert np.allclose(np.asarray(h), [[0] * 4, [1] * 4])    # blocked agents take the new random heading


def test_winner_moves_loser_stays_and_same_cell_move():
    passable = np.ones((5, 5), bool)
    pos = [[1.5, 2.5], [3.5, 2.5], [0.1, 0.1]]
    heading = [0.0, np.pi, np.pi / 4]            # both first two propose cell (2, 2); third stays in its cell
    (p, h, moved, new_cells, entered), w = _motor(pos, heading, [11, 13, 0], passable)
    moved = np.asarray(moved)
    assert moved.tolist() == [True, False, True]   # least priority (agent 0) wins
    assert int(new_cells[0]) == 12 and int(new_cells[2]) == 0
    assert np.flatnonzero(np.asarray(entered)).tolist() == [0, 12]   # cells entered, own cell included
    occ = np.asarray(occupancy(new_cells, jnp.ones(3, bool), (5, 5)))
    assert occ.sum() == 3 and occ.flat[12] and occ.flat[13]


def test_claim_rounds_let_followers_into_vacated_cells():
    """A chain heading east in a corridor, front agent first: with one claim round only the
    front moves; each further round lets the next follower into the cell just vacated, but
    only if it comes after the leaver in the priority order (the sequential update's order).
    Two followers of one vacated cell: the earlier one gets in.  Both kernels agree."""
    passable = np.ones((3, 8), bool)
    pos = [[3.5, 1.5], [2.5, 1.5], [1.5, 1.5]]
    heading = [0.0, 0.0, 0.0]
    cells = [1 * 8 + 3, 1 * 8 + 2, 1 * 8 + 1]
    for rounds, prio, want in ((1, [0, 1, 2], [True, False, False]), (2, [0, 1, 2], [True, True, False]),
                               (3, [0, 1, 2], [True, True, True]), (3, [1, 0, 2], [True, False, False]),
                               (3, [0, 2, 1], [True, True, False])):
        outs = [_motor(pos, heading, cells, passable, claim, rounds, prio)[0] for claim in ("sort", "scatter")]
        for a, b in zip(*outs):
            assert np.array_equal(np.asarray(a), np.asarray(b))
        assert np.asarray(outs[0][2]).tolist() == want, (rounds, prio)
        occ = np.asarray(occupancy(outs[0][3], jnp.ones(3, bool), (3, 8)))
        assert occ.sum() == 3
    # Agents 1 (from the west) and 2 (from the north-west, diagonal) both follow into (3, 1):
    # the one with the lesser priority of those after the leaver gets in.
    pos2 = [[3.5, 1.5], [2.5, 1.5], [2.5, 0.5]]
    heading2 = [0.0, 0.0, np.pi / 4]
    for prio, winner in (([0, 1, 2], 1), ([0, 2, 1], 2), ([1, 0, 2], 2)):
        (p, h, moved, new_cells, entered), _ = _motor(pos2, heading2, [11, 10, 2], passable, rounds=2, prio=prio)
        assert np.flatnonzero(np.asarray(moved)).tolist() == [0, winner]
        assert int(new_cells[winner]) == 11


def test_sort_claim_ignores_priorities_repeated_by_non_contenders():
    # Dead slots hold junk ids, so their priorities may repeat a live agent's: neither sort
    # path may let a non-contender disturb that agent's claim.
    rng = np.random.default_rng(1)
    n, cells = 2000, 300
    target = jnp.asarray(rng.integers(0, cells, n), jnp.int32)
    prio = rng.integers(0, 2 ** 32 - 1, n, dtype=np.uint64).astype(np.uint32)
    contend = rng.random(n) < 0.5
    prio[~contend] = prio[contend][:(~contend).sum()]
    want = claim_scatter(target, jnp.asarray(prio), jnp.asarray(contend), cells)
    for packed in (True, False):
        got = claim_sort(target, jnp.asarray(prio), jnp.asarray(contend), cells, packed=packed)
        for g, w in zip(got, want):
            assert np.array_equal(np.asarray(g), np.asarray(w))
