"""The step and rollouts: invariants, determinism, batch/slot/chunk/resume equality."""
import dataclasses

import jax
import numpy as np
import pytest

from physarum_jax.model.params import make_params
from physarum_jax.model.step import Model
from physarum_jax.runs.batch import group_size_for, run_batch
from physarum_jax.runs.checkpoint import load_checkpoint, save_checkpoint
from physarum_jax.runs.rollout import seed_keys
from physarum_jax.testing import invariant_violations, state_field


def check_invariants(state, geom):
    # The checker the long-run experiment uses (experiments/invariants.py): on the lattice, on
    # passable cells, one agent per cell, occupancy == positions, finite trail, distinct live
    # ids below next_id, `moved` only for the living.
    bad = invariant_violations(state, geom.passable)
    assert not bad, bad


def test_invariant_checker_catches_broken_states(small_model):
    st = small_model.init(jax.random.key(3))
    assert invariant_violations(st, small_model.geom.passable) == []
    occ = np.asarray(st.occ).copy()
    occ[np.unravel_index(np.flatnonzero(~occ)[0], occ.shape)] = True     # a cell marked with no agent
    assert any("occupancy" in v for v in invariant_violations(st.replace(occ=occ), small_model.geom.passable))
    pos = np.asarray(st.agents.pos).copy()
    pos[:, 1] = pos[:, 0]                                                # two agents in one cell
    bad = st.replace(agents=st.agents.replace(pos=pos))
    assert any("share a cell" in v for v in invariant_violations(bad, small_model.geom.passable))
    moved = np.asarray(st.agents.moved).copy()
    moved[~np.asarray(st.agents.alive)] = True                           # a dead slot that moved
    bad = st.replace(agents=st.agents.replace(moved=moved))
    assert any("dead slot" in v for v in invariant_violations(bad, small_model.geom.passable))


def test_invariants_over_rollout(small_model, jstep):
    st = small_model.init(jax.random.key(3))
    _, run_key = seed_keys(3)
    for t in range(120):
        st = jstep(st, jax.random.fold_in(run_key, st.t))
        if t % 10 == 9:
            check_invariants(st, small_model.geom)
    assert int(st.t) == 120 and int(st.population) < 1200


@pytest.mark.parametrize("unit", ["px", "obstacle"])
def test_invariants_with_obstacles_exposure(unit):
    from physarum_jax.model.arena import HABITABLE, OBSTACLE, SOURCE, WALL, arena_from_masks
    k = np.full((30, 40), HABITABLE, np.uint8)
    k[0, :] = WALL
    k[10:20, 15:25] = OBSTACLE
    k[15, 3] = SOURCE
    k[15, 36] = SOURCE
    m = Model.build(arena_from_masks(k, population=900), exposure_unit=unit)
    st = m.init(jax.random.key(0))
    assert np.asarray(st.occ)[10:20, 15:25].mean() > 0.5    # whole-arena coverage includes obstacles
    step = jax.jit(m.step)
    for t in range(60):
        st = step(st, jax.random.key(t))
    check_invariants(st, m.geom)


def test_determinism_same_key_same_bits(small_model, jstep):
    a = small_model.init(jax.random.key(5))
    b = small_model.init(jax.random.key(5))
    for t in range(20):
        a = jstep(a, jax.random.key(t))
        b = jstep(b, jax.random.key(t))
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        assert np.array_equal(np.asarray(x), np.asarray(y))


def test_vmapped_slot_equals_single_run_with_its_params(small_model):
    p0 = small_model.params()
    p1 = small_model.params({"sensor_offset": 5.0, "damping": 0.8})
    batch = run_batch(small_model, [p0, p1, p0], [7, 8, 9], 200, 100, chunk_steps=200)
    single = run_batch(small_model, p1, [8], 200, 100, chunk_steps=100)
    assert np.array_equal(batch.occ[1], single.occ[0])
    assert np.array_equal(np.asarray(batch.state.agents.pos)[1], np.asarray(single.state.agents.pos)[0])
    assert np.array_equal(np.asarray(batch.state.trail)[1], np.asarray(single.state.trail)[0])
    assert not np.array_equal(batch.occ[0], batch.occ[1])


def test_sort_and_scatter_claims_give_identical_runs(small_arena):
    a = run_batch(Model.build(small_arena, claim="sort"), Model.build(small_arena).params(), [1], 100, 50)
    m = Model.build(small_arena, claim="scatter")
    b = run_batch(m, m.params(), [1], 100, 50)
    assert np.array_equal(a.occ, b.occ) and np.array_equal(
        np.asarray(a.state.agents.pos), np.asarray(b.state.agents.pos)
    )


def test_checkpoint_resume_bit_identical(small_model, tmp_path, jstep):
    st = small_model.init(jax.random.key(2))
    for t in range(30):
        st = jstep(st, jax.random.key(t))
    save_checkpoint(tmp_path / "c.npz", st, {"note": 1})
    back, meta = load_checkpoint(tmp_path / "c.npz", st)
    assert meta == {"note": 1}
    x = jstep(st, jax.random.key(99))
    y = jstep(back, jax.random.key(99))
    for u, v in zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y)):
        assert np.array_equal(np.asarray(u), np.asarray(v))


@pytest.fixture(scope="module", params=["shrink", "grow"])
def mode_model(request, small_model, grow_queries):
    """(model, params) of each agent mode: the small arena's filled blob, and grow mode's first
    query on the loop map (conftest.grow_queries)."""
    if request.param == "shrink":
        return small_model, small_model.params()
    arena = grow_queries[2][0]
    return Model.build(arena), make_params(arena)


def test_interrupted_chunked_run_resumes_identically(mode_model, tmp_path, monkeypatch):
    import physarum_jax.runs.checkpoint as ck
    model, p = mode_model
    full = run_batch(model, p, [4, 5], 300, 50, chunk_steps=100)
    calls = {"n": 0}
    orig = ck.ChunkStore.save

    def flaky(self, i, state, sn):
        orig(self, i, state, sn)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
    monkeypatch.setattr(ck.ChunkStore, "save", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_batch(model, p, [4, 5], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path)
    monkeypatch.setattr(ck.ChunkStore, "save", orig)
    resumed = run_batch(model, p, [4, 5], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path)
    assert calls["n"] == 2
    assert np.array_equal(full.occ, resumed.occ) and np.array_equal(full.population, resumed.population)
    assert np.array_equal(np.asarray(full.state.agents.pos), np.asarray(resumed.state.agents.pos))


def test_chunking_and_batch_size_do_not_change_results(small_model, small_run):
    one = run_batch(small_model, small_model.params(), [2], 600, 100, chunk_steps=600)
    assert np.array_equal(one.occ[0], small_run.occ[2])
    assert np.array_equal(one.population[0], small_run.population[2])


@pytest.mark.slow
def test_groups_do_not_change_results(small_model, tmp_path):
    """Runs made in consecutive groups (as on several CPU devices) equal one batch, with or
    without checkpoints, whether a group's parameters differ per run (batched) or not."""
    p = small_model.params()
    plist = [p, dataclasses.replace(p, sensor_offset=p.sensor_offset - 1), p]
    one = run_batch(small_model, plist, [0, 1, 2], 300, 100, chunk_steps=300)
    grouped = run_batch(small_model, plist, [0, 1, 2], 300, 100, chunk_steps=300, group_size=2,
                        checkpoint_dir=tmp_path)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["group_0000", "group_0001"]
    assert grouped.seeds == [0, 1, 2] and np.array_equal(grouped.t, one.t)
    for f in ("occ", "population", "moved"):
        assert np.array_equal(getattr(grouped, f), getattr(one, f))
    for a, b in zip(jax.tree_util.tree_leaves(grouped.state), jax.tree_util.tree_leaves(one.state)):
        assert np.array_equal(np.asarray(a), np.broadcast_to(np.asarray(b), np.shape(a)))
    assert grouped.state_axes.t is None and grouped.state_axes.params.damping == 0
    resumed = run_batch(small_model, plist, [0, 1, 2], 300, 100, chunk_steps=300, group_size=2,
                        checkpoint_dir=tmp_path)    # every group done: read back, nothing run
    assert np.array_equal(resumed.occ, grouped.occ)


def test_group_size_for():
    assert group_size_for(48, 16, "cpu") == 16 and group_size_for(8, 16, "cpu") == 8
    assert group_size_for(48, 1, "cpu") == 48 and group_size_for(64, 8, "gpu") == 64


def test_rollout_shrinks(small_run):
    pop = small_run.population
    assert (pop[:, -1] < pop[:, 0]).all() and (np.asarray(small_run.state.overflow) == 0).all()


def _corridor_kind(pad):
    """A room with two sources and a 6-px corridor running east to x=89: the lattice edge
    (pad 0) or a wall of ``pad`` px."""
    from physarum_jax.model.arena import HABITABLE, SOURCE, WALL
    k = np.full((40, 90 + pad), WALL, np.uint8)
    k[3:37, 3:50] = HABITABLE
    k[17:23, 50:90] = HABITABLE
    k[10:13, 8:11] = SOURCE
    k[27:30, 8:11] = SOURCE
    return k


@pytest.mark.slow
def test_dead_end_at_lattice_edge_retracts_like_one_at_a_wall():
    """With the lattice edge as wall, a corridor dead-ending at the edge empties like the same
    corridor ending at a wall (agents in its far 30 px agree within seed noise); with the
    mirrored edge of old it stays full."""
    from physarum_jax.model.arena import arena_from_masks
    seeds, steps = [0, 1, 2], 1200

    def corridor(pad, edge):
        m = Model.build(arena_from_masks(_corridor_kind(pad), f"pad{pad}", population=1500), edge=edge)
        # Compaction off: the result is the same (tested below), and it compiles fewer programs.
        r = run_batch(m, m.params(), seeds, steps, 400, chunk_steps=steps, compaction=False)
        return r.occ[:, :, 17:23, 60:90].sum((2, 3)).astype(float)   # (seeds, snapshots)

    at_edge, at_wall = corridor(0, "wall"), corridor(12, "wall")
    se = np.sqrt(at_edge.var(0, ddof=1) / len(seeds) + at_wall.var(0, ddof=1) / len(seeds))
    assert (np.abs(at_edge.mean(0) - at_wall.mean(0)) <= 3 * se + 6).all(), (at_edge.mean(0), at_wall.mean(0))
    assert at_wall.mean(0)[-1] < 0.75 * at_wall.mean(0)[0]                 # it does retract
    mirrored = corridor(0, "mirror")
    assert mirrored.mean(0)[-1] > 1.3 * at_wall.mean(0)[-1]                # the old edge held it


def test_non_finite_field_stops_the_run(small_model):
    """A field that overflows float32 stops the run with one clear error, never metrics."""
    import dataclasses

    import jax.numpy as jnp
    import pytest

    from physarum_jax.errors import InputError
    p = small_model.params()
    bad = dataclasses.replace(p, wall_factor=jnp.float32(jnp.inf))
    with pytest.raises(InputError, match="non-finite by step 50"):
        run_batch(small_model, bad, [0], 100, 50, chunk_steps=50)


def test_fusion_boundaries_change_no_decision(small_arena):
    """The CPU fusion boundaries are a performance tactic only.  Over 200 steps every
    discrete state (occupancy frames, alive, moved, overflow) is identical with them on and
    off; positions and headings agree to float32 rounding (XLA fuses the heading arithmetic
    differently, which moves last bits; measured: 188 positions, 484 heading components)."""
    runs = []
    for on in (True, False):
        m = Model.build(small_arena, fusion_boundaries=on)
        runs.append(run_batch(m, m.params(), [5], 200, 100, chunk_steps=200))
    a, b = runs
    assert np.array_equal(a.occ, b.occ) and np.array_equal(a.population, b.population)
    for f in ("alive", "moved", "occ", "overflow"):
        assert np.array_equal(np.asarray(state_field(a.state, f)), np.asarray(state_field(b.state, f)))
    alive = np.asarray(a.state.agents.alive)[0]
    for f in ("pos", "heading", "trail"):
        x, y = np.asarray(state_field(a.state, f))[0], np.asarray(state_field(b.state, f))[0]
        if f != "trail":
            x, y = x[:, alive], y[:, alive]
        assert np.allclose(x, y, rtol=0, atol=1e-4), f


def test_advance_compiles_once_across_groups_and_chunks(small_model):
    """One compiled program serves every group and every chunk of a batch."""
    from physarum_jax.runs import batch as B
    made = []
    real = B.Batch

    class Counting(real):
        def __post_init__(self):
            super().__post_init__()
            made.append(self)

    B.Batch = Counting
    try:
        run_batch(small_model, small_model.params(), [0, 1, 2, 3], 200, 50, chunk_steps=50, group_size=2,
                  compaction=False)
    finally:
        B.Batch = real
    assert len(made) == 1 and sum(k[0] == "advance" for k in made[0]._exe) == 1


def test_batched_intervals_warn(small_model):
    import dataclasses
    import warnings

    import jax.numpy as jnp
    p = small_model.params()
    q = dataclasses.replace(p, division_interval=jnp.int32(5))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        run_batch(small_model, [p, q], [0, 1], 20, 10, chunk_steps=20)
    assert any("division_interval differ" in str(x.message) for x in w)


def _equal_runs(a, b):
    assert np.array_equal(a.t, b.t) and np.array_equal(a.population, b.population)
    assert np.array_equal(a.occ, b.occ) and np.array_equal(a.moved, b.moved)
    for f in ("pos", "heading", "ids", "alive", "moved", "occ", "trail", "overflow", "next_id"):
        assert np.array_equal(np.asarray(state_field(a.state, f)), np.asarray(state_field(b.state, f))), f


def _capacities(fn):
    """The agent capacities of the programs that ``fn()`` ran (each once), and its result."""
    from physarum_jax.runs import batch as B
    caps, real = [], B.Batch

    class Counting(real):
        def _call(self, name, *args):
            if self.model.static.capacity not in caps:
                caps.append(self.model.static.capacity)
            return super()._call(name, *args)

    B.Batch = Counting
    try:
        return caps, fn()
    finally:
        B.Batch = real


@pytest.mark.slow
def test_compaction_changes_no_result(small_arena, tmp_path):
    """Re-packed into smaller buckets between chunks, a batch gives bit-identical results,
    whatever the chunking, the batch composition and a resume."""
    m = Model.build(small_arena, capacity=4 * small_arena.population)
    p = m.params()
    caps, on = _capacities(lambda: run_batch(m, p, [3, 4], 300, 50, chunk_steps=100))
    assert caps[0] == m.static.capacity and min(caps) < m.static.capacity // 3     # it did compact
    off = run_batch(m, p, [3, 4], 300, 50, chunk_steps=300, compaction=False)
    _equal_runs(on, off)
    one = run_batch(m, p, [4], 300, 50, chunk_steps=50)
    assert np.array_equal(one.occ[0], on.occ[1]) and np.array_equal(one.state.agents.pos[0], on.state.agents.pos[1])
    with pytest.raises(KeyboardInterrupt):
        run_batch(m, p, [3, 4], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path,
                  until=lambda t, occ, first: (_ for _ in ()).throw(KeyboardInterrupt) if t[-1] >= 200 else False)
    _equal_runs(run_batch(m, p, [3, 4], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path), on)


def test_a_run_compacted_below_its_initial_blob_resumes_from_its_checkpoint(small_arena, tmp_path):
    """A finished (or interrupted) run whose last chunk was saved in a bucket smaller than the
    initial population resumes (a template for reading the checkpoint made from the initial
    blob re-packed into that bucket would not fit it)."""
    m = Model.build(small_arena)
    p = m.params({"removal_max": 40.0})                 # a blob that shrinks fast
    caps, first = _capacities(lambda: run_batch(m, p, [3], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path))
    assert min(caps) < small_arena.population          # saved below the initial blob
    again = run_batch(m, p, [3], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path)   # all chunks done
    _equal_runs(again, first)
    with pytest.raises(KeyboardInterrupt):
        run_batch(m, p, [3], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path / "cut",
                  until=lambda t, occ, first: (_ for _ in ()).throw(KeyboardInterrupt) if t[-1] >= 200 else False)
    _equal_runs(run_batch(m, p, [3], 300, 50, chunk_steps=100, checkpoint_dir=tmp_path / "cut"), first)


def test_a_compacted_run_on_one_device_fetches_each_program_once(small_arena, monkeypatch):
    """On one device a re-packed (host) state and a program's own output have the same
    signature, so each bucket's program is compiled (or loaded) once, not twice."""
    from physarum_jax.runs import programs as B
    fetched, real = [], B.compiled

    def counting(fn, args, fingerprint, loaded=None):
        fetched.append((fingerprint[0], jax.tree_util.tree_leaves(args)[0].shape))
        return real(fn, args, fingerprint, loaded)

    monkeypatch.setattr(B, "compiled", counting)
    m = Model.build(small_arena)
    run_batch(m, m.params({"removal_max": 40.0}), [3], 300, 50, chunk_steps=100, n_devices=1)
    buckets = {s for name, s in fetched if name == "advance"}
    assert len(buckets) >= 2                              # it did compact
    assert sorted(fetched) == sorted(set(fetched))        # and fetched each program once


def test_groups_stopped_at_different_chunks_join_into_one_result(small_arena):
    """``until`` stops each group of a batch on its own: one group after its first chunk, the
    other at the end.  The result spans the longest; the early group's snapshots after its stop
    repeat its last one, ``steps_run`` says where each stopped, and the late group's run equals
    the same run made alone (groups stopped at different steps still concatenate)."""
    m = Model.build(small_arena)
    p = m.params()
    res = run_batch(m, p, [3, 4], 300, 50, chunk_steps=100, group_size=1,
                    until=lambda t, occ, first: first == 0 and t[-1] >= 100)
    assert res.occ.shape[:2] == (2, 7) and list(res.t) == [0, 50, 100, 150, 200, 250, 300]
    assert [res.steps_run(0), res.steps_run(1)] == [100, 300]
    assert all(np.array_equal(res.occ[0, k], res.occ[0, 2]) for k in range(3, 7))
    assert (res.population[0, 2:] == res.population[0, 2]).all()
    alone = run_batch(m, p, [4], 300, 50, chunk_steps=100)
    assert np.array_equal(alone.occ[0], res.occ[1]) and alone.steps_run(0) == 300


@pytest.mark.slow
def test_compaction_redoes_a_chunk_that_outgrows_its_bucket():
    """A blob that grows past its bucket within a chunk: the chunk is run again at a larger
    one, so children are lost only where they would be at full capacity."""
    from physarum_jax.model.arena import arena_from_masks
    from physarum_jax.runs.capacity import bucket_above, buckets, capacity_for
    from physarum_jax.testing import small_kind
    arena = arena_from_masks(small_kind(), "sparse", population=300)     # 1,700 free cells
    # Room for 4x the blob, not all 1,700 cells: the blob outgrows its buckets one by one and
    # then overflows at full capacity as well, where the run without compaction loses the same
    # children (its chunk of 200 steps is the full bucket's own program).
    m = Model.build(arena, capacity=4 * 300)
    grow = m.params({"division_max": 81.0, "removal_max": 81.0})   # division, no removal
    caps, on = _capacities(lambda: run_batch(m, grow, [1], 400, 50, chunk_steps=200))
    off = run_batch(m, grow, [1], 400, 50, chunk_steps=200, compaction=False)
    assert off.state.overflow[0] > 0                                # full capacity overflowed too
    _equal_runs(on, off)
    first = capacity_for(300, m.static.capacity)
    assert on.population[0, -1] > first and first in caps and len(set(caps)) >= 3   # outgrew it, redone
    # 1000 / sqrt(2)**k rounded up to a multiple of 128: 1000, 768, 512, 384, 256, 128; the least
    # that holds 1.05 n + 64.
    assert buckets(1000) == (1000, 768, 512, 384, 256, 128)
    assert capacity_for(100, 1000) == 256 and capacity_for(0, 1000) == 128 and capacity_for(900, 1000) == 1000
    assert bucket_above(256, 1000) == 384 and bucket_above(768, 1000) == 1000 and bucket_above(1000, 1000) == 1000


def test_compile_cache_folder(monkeypatch, tmp_path):
    from physarum_jax.runs.compile_cache import default_dir
    monkeypatch.setenv("PHYSARUM_JAX_CACHE", str(tmp_path / "c"))
    assert default_dir() == tmp_path / "c"
    monkeypatch.setenv("PHYSARUM_JAX_CACHE", "off")
    assert default_dir() is None
    monkeypatch.delenv("PHYSARUM_JAX_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_dir() == tmp_path / "physarum-jax" / "xla"


@pytest.mark.slow
def test_executable_store_loads_what_it_stored(small_model, monkeypatch, tmp_path):
    """A second program with the same inputs is loaded whole from the store (no tracing) and
    gives the same bits; a damaged entry is compiled afresh; another model is another key."""
    from physarum_jax.runs import compile_cache
    monkeypatch.setattr(compile_cache, "executable_dir", lambda: tmp_path / "executables")
    m = Model.build(small_model.arena, capacity=1301)   # programs no other test compiles
    first = run_batch(m, m.params(), [5], 70, 35, chunk_steps=70, compaction=False)
    stored = sorted((tmp_path / "executables").glob("*.exe"))
    assert len(stored) == 2                                   # init and advance
    loads, real = [], compile_cache.serialize_executable.deserialize_and_load
    monkeypatch.setattr(compile_cache.serialize_executable, "deserialize_and_load",
                        lambda *a, **k: loads.append(1) or real(*a, **k))
    traced, real_lower = [], compile_cache.trace_and_lower
    monkeypatch.setattr(compile_cache, "trace_and_lower", lambda *a: traced.append(1) or real_lower(*a))
    again = lambda: run_batch(m, m.params(), [5], 70, 35, chunk_steps=70, compaction=False)  # noqa: E731
    _equal_runs(again(), first)                               # the same process: nothing loaded
    assert not loads and not traced
    compile_cache.forget_loaded()                             # as a new process
    _equal_runs(again(), first)
    assert len(loads) == 2 and not traced
    for f in stored:
        f.write_bytes(b"garbage")
    compile_cache.forget_loaded()
    _equal_runs(again(), first)
    # Each damaged entry is compiled afresh: XLA's cache hands its copy back, which cannot be
    # stored, so the program is traced once more under a fresh name and stored again.
    assert len(traced) == 4
    from physarum_jax.runs import store
    assert all(store.unseal(f, f.stem) is not None for f in stored)
    other = Model.build(small_model.arena, wall_depth=2)
    args = (np.zeros((1, 2), np.uint32),)
    assert (compile_cache.executable_key(("init", other.fingerprint), args)
            != compile_cache.executable_key(("init", small_model.fingerprint), args))
    assert (compile_cache.executable_key(("init", small_model.fingerprint), args)
            != compile_cache.executable_key(("init", small_model.fingerprint), (np.zeros((2, 2), np.uint32),)))


@pytest.mark.slow
def test_a_compacted_run_loads_its_next_bucket_in_the_background(small_arena, monkeypatch, tmp_path):
    """With the store warm, a bucket's program is loaded on the loader thread while the segment
    before it runs (compile_cache.prefetch, keyed by the argument shapes alone), each stored
    program once, nothing is traced, and the run is the one the cold store gave; run again in
    the same process it loads nothing (compile_cache.remembered)."""
    import threading

    from physarum_jax.runs import compile_cache
    monkeypatch.setattr(compile_cache, "executable_dir", lambda: tmp_path / "executables")
    # A capacity and snapshots every 25 steps that no other test uses: programs no other test in
    # this process compiles (XLA's cache would hand them back, and they would not be stored).
    m = Model.build(small_arena, capacity=1327)
    p = m.params({"removal_max": 60.0})
    run = lambda: run_batch(m, p, [3], 600, 25, chunk_steps=100, n_devices=1)  # noqa: E731
    caps, first = _capacities(run)
    stored = list((tmp_path / "executables").glob("*.exe"))
    assert len(caps) >= 3 and len(stored) == len(caps) + 1          # buckets and init, all stored
    loads, real = [], compile_cache.serialize_executable.deserialize_and_load
    monkeypatch.setattr(compile_cache.serialize_executable, "deserialize_and_load",
                        lambda *a, **k: loads.append(threading.current_thread().name) or real(*a, **k))
    traced, real_lower = [], compile_cache.trace_and_lower
    monkeypatch.setattr(compile_cache, "trace_and_lower", lambda *a: traced.append(1) or real_lower(*a))
    compile_cache.forget_loaded()   # as a new process: every program comes from the store
    _equal_runs(run(), first)
    assert not traced and len(loads) == len(stored)
    assert any(t.startswith("physarum-load") for t in loads)
    del loads[:]
    _equal_runs(run(), first)       # again in this process (a sweep's next chunk): nothing loaded
    assert not traced and not loads


def test_occlusion_changes_only_agents_near_walls(small_arena):
    """One step from the same state and key with and without sensor occlusion: the motor stage
    is the same, and the new headings differ only for agents within a sensor offset of an
    impassable px (or the lattice edge); near the pillar some do differ."""
    from scipy import ndimage
    plain, occl = Model.build(small_arena), Model.build(small_arena, occlusion_samples=7)
    st, step = plain.init(jax.random.key(1)), jax.jit(plain.step)
    for t in range(30):     # a developed field first
        st = step(st, jax.random.key(100 + t))
    key = jax.random.key(2)
    a, b = step(st, key), jax.jit(occl.step)(st, key)
    check_invariants(b, occl.geom)
    assert np.array_equal(np.asarray(a.agents.pos), np.asarray(b.agents.pos))
    clear = ndimage.distance_transform_edt(np.pad(np.asarray(plain.geom.passable), 1))[1:-1, 1:-1]
    pos = np.asarray(a.agents.pos)
    live = np.asarray(a.agents.alive)
    cx, cy = np.floor(pos).astype(int)
    far = live & (clear[np.clip(cy, 0, clear.shape[0] - 1), np.clip(cx, 0, clear.shape[1] - 1)] > 7 + 2)
    same = np.all(np.asarray(a.agents.heading) == np.asarray(b.agents.heading), axis=0)
    assert far.sum() > 50 and same[far].all()
    assert (~same[live & ~far]).sum() > 10


def test_edge_occluders_are_the_walls_joined_to_the_lattice_edge():
    """``occluders="edge"``: a wall joined to the border blocks a sensor's view, a wall island
    (a pillar) does not; ``"all"``: both do (every impassable px)."""
    from physarum_jax.model.arena import HABITABLE, SOURCE, WALL, arena_from_masks
    from physarum_jax.model.step import see_through
    k = np.full((30, 40), HABITABLE, np.uint8)
    k[0, :] = k[-1, :] = k[:, 0] = k[:, -1] = WALL
    k[:12, 20] = WALL                 # joined to the top wall
    k[18:22, 10:13] = WALL            # an island
    k[25, 3], k[25, 36] = SOURCE, SOURCE
    geom = Model.build(arena_from_masks(k, population=300)).geom
    edge, every = np.asarray(see_through(geom, "edge")), np.asarray(see_through(geom, "all"))
    assert not edge[5, 20] and edge[19, 11] and not every[5, 20] and not every[19, 11]
    assert edge[15, 15] and every[15, 15]


def test_static_rejects_unknown_choices_by_name():
    from physarum_jax.errors import InputError
    from physarum_jax.model.params import Static
    for field, bad in (("exposure_unit", "building"), ("claim", "bogus"), ("edge", "torus")):
        with pytest.raises(InputError, match=field):
            Static(10, 10, 16, **{field: bad})
