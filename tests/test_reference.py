"""The sequential engine: compiled equals interpreted step by step, and the parallel model
tracks it at scale (>= 10k agents, >= 1,000 steps)."""
import numpy as np
import pytest

from physarum_jax.model.step import Model
from physarum_jax.planner.generate import generated_arena
from physarum_jax.runs.batch import run_batch
from physarum_jax.runs.reference import SequentialModel, has_compiler, run_sequential

needs_numba = pytest.mark.skipif(not has_compiler(), reason="numba not installed (pip install -e '.[reference]')")


def _same(a, b):
    return (np.array_equal(a.pos, b.pos) and np.array_equal(a.heading, b.heading) and np.array_equal(a.occ, b.occ)
            and np.array_equal(a.trail, b.trail) and np.array_equal(a.moved, b.moved))


@needs_numba
def test_compiled_engine_equals_interpreted_reference(small_arena):
    """One random stream, the same draws: equal bit for bit over 60 steps (6 divisions,
    30 removals), and both follow the rule invariants."""
    m_py = SequentialModel(small_arena, 3, compiled=False)
    m_c = SequentialModel(small_arena, 3, compiled=True)
    for _ in range(60):
        m_py.step()
        m_c.step()
        assert _same(m_py, m_c)
    cells = np.floor(m_c.pos).astype(int)
    assert len({(x, y) for x, y in cells}) == m_c.population              # one agent per cell
    assert m_c.occ.sum() == m_c.population and m_c.occ[cells[:, 1], cells[:, 0]].all()
    assert m_c.passable[cells[:, 1], cells[:, 0]].all()
    assert m_c.population < small_arena.population


@needs_numba
def test_sequential_follows_events():
    """A removed source stops projecting: the sequential model reads the sidecar's events."""
    import dataclasses
    a = generated_arena("pillars", 1, shape=(60, 90), population=600)
    a = dataclasses.replace(a, events=({"step": 5, "remove_sources": [2]},))
    m = SequentialModel(a, 0)
    for _ in range(4):
        m.step()
    before = m.trail[a.sources == 2].mean()
    for _ in range(6):
        m.step()
    assert m.trail[a.sources == 2].mean() < before * 0.9


@pytest.mark.slow
@needs_numba
def test_parallel_tracks_sequential_at_scale():
    """An unseen generated arena of 12k agents, 1,200 steps, 2 seeds each: the parallel
    model's mean population is within 10 % of the sequential one at every snapshot, and the
    fractions of successful moves agree within 1.5 percentage points."""
    arena = generated_arena("rooms", 4, shape=(120, 160), population=12000)
    steps, every, seeds = 1200, 100, [0, 1]
    seq = run_sequential(arena, seeds, steps, every, workers=2)
    model = Model.build(arena)
    par = run_batch(model, model.params(), seeds, steps, every, chunk_steps=600)
    ps, pp = seq.population.mean(0), par.population.mean(0)
    assert ps[-1] < 0.75 * ps[0]                                     # it did shrink
    assert (np.abs(pp - ps) / ps).max() < 0.10, (pp, ps)
    assert abs(par.moved[:, 1:].mean() - seq.moved[:, 1:].mean()) < 0.015
