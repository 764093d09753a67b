"""How far the parallel claim drifts from sequential semantics.

    python experiments/reference_drift.py [--seeds 4] [--steps 1500] [--out results/reference_drift.json]

Runs the JAX model and the sequential NumPy reference (agents one at a time, random order)
on the same small arena (the test arena: 40x56 px, a wall pillar, 1,200 agents) and compares
the fraction of successful moves, the population over time and the final path metrics.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import small_kind  # noqa: E402

from physarum_jax.arena import arena_from_masks  # noqa: E402
from physarum_jax.batch import run_batch  # noqa: E402
from physarum_jax.io import write_json  # noqa: E402
from physarum_jax.report import json_safe  # noqa: E402
from physarum_jax.reference import SequentialModel  # noqa: E402
from physarum_jax.stats.metrics import ArenaOptimum, path_metrics  # noqa: E402
from physarum_jax.step import Model  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--out", default="results/reference_drift.json")
    a = ap.parse_args()
    arena = arena_from_masks(small_kind(), "small", population=1200)
    model = Model.build(arena)
    opt = ArenaOptimum(arena)
    seeds = list(range(a.seeds))
    par = run_batch(model, model.params(), seeds, a.steps, a.every)
    seq_pop, seq_frac, seq_metrics = [], [], []
    for s in seeds:
        m = SequentialModel(arena, s)
        pops = [m.population]
        for t in range(a.steps):
            m.step()
            if (t + 1) % a.every == 0:
                pops.append(m.population)
        seq_pop.append(pops)
        seq_frac.append(m.moves_made / m.moves_tried)
        seq_metrics.append(path_metrics(m.occ, opt))
    par_metrics = [path_metrics(par.occ[b, -1], opt) for b in range(len(seeds))]
    keys = ("path_found", "length_ratio", "n_loops", "band_width")
    rep = {"arena": "40x56, pillar, 1200 agents", "steps": a.steps, "seeds": seeds, "t": par.t.tolist(),
           "parallel": {"moved_fraction": float(par.moved[:, 1:].mean()), "population_mean": par.population.mean(0).tolist(),
                        "final": [{k: m[k] for k in keys} for m in par_metrics]},
           "sequential": {"moved_fraction": float(np.mean(seq_frac)), "population_mean": np.mean(seq_pop, 0).tolist(),
                          "final": [{k: m[k] for k in keys} for m in seq_metrics]}}
    rep = json_safe(rep)
    write_json(a.out, rep)
    print(json.dumps({k: v for k, v in rep.items() if k != "t"}, indent=1))


if __name__ == "__main__":
    main()
