"""The parallel claim against the sequential reference (agents one at a time, random order)."""
import numpy as np

from physarum_jax.batch import run_batch
from physarum_jax.reference import SequentialModel
from physarum_jax.stats.metrics import ArenaOptimum, frame_summary


def test_parallel_tracks_sequential_reference(small_arena, small_model):
    steps, every, seeds = 600, 100, [0, 1, 2]
    par = run_batch(small_model, small_model.params(), seeds, steps, every, chunk_steps=600)
    seq_pop, seq_frac = [], []
    for s in seeds:
        m = SequentialModel(small_arena, s)
        pops = [m.population]
        for t in range(steps):
            m.step()
            if (t + 1) % every == 0:
                pops.append(m.population)
        seq_pop.append(pops)
        seq_frac.append(m.moves_made / m.moves_tried)
    seq_pop = np.array(seq_pop, float)
    # Both shrink, and the parallel population stays within 25 % of the sequential mean.
    assert (seq_pop[:, -1] < seq_pop[:, 0]).all()
    rel = np.abs(par.population.mean(0) - seq_pop.mean(0)) / seq_pop.mean(0)
    assert rel.max() < 0.15, (par.population.mean(0), seq_pop.mean(0))
    # The fraction of successful moves agrees to within 3 percentage points (both about 10 %).
    assert abs(par.moved[:, 1:].mean() - np.mean(seq_frac)) < 0.03
    opt = ArenaOptimum(small_arena)
    assert all(frame_summary(par.occ[b, -1], opt)["path_found"] for b in range(len(seeds)))
