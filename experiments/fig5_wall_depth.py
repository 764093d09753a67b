"""Fig. 5 check of the wall-repellent depth: mean clearance per arm for wall_depth 1 and 4.

    python experiments/fig5_wall_depth.py DEPTH [--seeds 2]

Three arms on the same seeds (repellent never on; on at 5000; on at 5000 and doubled at 7500),
mean clearance of the blob path at steps 5000, 7500 and 10000.
"""
import argparse
import dataclasses

import jax.numpy as jnp
import numpy as np

from physarum_jax.model.arena import load_arena
from physarum_jax.model.step import Model
from physarum_jax.runs.batch import run_batch
from physarum_jax.stats.metrics import ArenaOptimum, path_metrics
from physarum_jax.studies.reproduce import arena_path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("depth", type=int)
    ap.add_argument("--seeds", type=int, default=2)
    a = ap.parse_args()
    arena = load_arena(arena_path("fig5"))
    model = Model.build(arena, wall_depth=a.depth)
    opt = ArenaOptimum(arena)
    base = model.params()
    arms = {"off": [0.0, 0.0], "on": [1.0, 1.0], "stronger": [1.0, 2.0]}
    plist, seeds = [], []
    for f in arms.values():
        for s in range(a.seeds):
            plist.append(
                dataclasses.replace(
                    base, events=dataclasses.replace(base.events, wall_factor=jnp.asarray(f, jnp.float32))
                )
            )
            seeds.append(s)
    r = run_batch(model, plist, seeds, 10000, 2500)
    for i, lab in enumerate(arms):
        for k, t in enumerate(r.t):
            if t in (5000, 7500, 10000):
                cl = [path_metrics(r.occ[a.seeds * i + b, k], opt)["clearance_mean"] for b in range(a.seeds)]
                print(a.depth, lab, int(t), np.round(cl, 2))


if __name__ == "__main__":
    main()
