"""Invariants over long runs: both claims, both obstacle modes.

    python experiments/invariants.py [--seeds 32] [--steps 20000] [--every 100]
        [--configs fig5:scatter,fig5:sort,fig7:scatter,fig7:sort] [--out docs/results/invariants.json]

Each config runs ``--seeds`` seeds of a figure arena (fig5: solid obstacles with its repellent
events; fig7: exposure-mode obstacles, removal every 4 steps) for ``--steps`` steps with one
claim kernel, in the batch path users run (vmapped, sharded over the host devices, compaction
on).  After every ``--every`` steps the whole batch State is checked on the host
(physarum_jax.testing.invariant_violations: one agent per cell, none on an impassable cell,
occupancy equal to the agents' cells, finite trail, distinct live ids, ``moved`` only for the
living) and the overflow count must never fall.  Both claims pick the same winners, so a sort
run's final state must equal, bit for bit, the scatter run of the same seed (compared by a
digest of every per-run field).  Finished configs are kept in ``--out`` and
skipped on a rerun.
"""
from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
import time

import numpy as np

from physarum_jax.io import write_atomic
from physarum_jax.model.arena import load_arena
from physarum_jax.model.step import Model
from physarum_jax.runs.batch import run_batch
from physarum_jax.studies.reproduce import FIGURES, arena_path
from physarum_jax.testing import invariant_violations, state_field


def run_config(fig_name, claim, seeds, steps, every):
    fig = FIGURES[fig_name]
    arena = load_arena(arena_path(fig.arena))
    model = Model.build(arena, claim=claim, wall_depth=fig.wall_depth)
    checks, violations, last_overflow = [0], [], {}

    def inspect(state, first):
        checks[0] += 1
        t = int(np.asarray(state.t).reshape(-1)[0])
        for line in invariant_violations(state, model.geom.passable):
            violations.append(f"step {t}: {line}")
        ov = np.asarray(state.overflow).reshape(-1)
        for i, o in enumerate(ov[:len(seeds)]):
            key = first + i
            if o < last_overflow.get(key, 0):
                violations.append(f"step {t}: run {key}: overflow count fell")
            last_overflow[key] = int(o)

    t0 = time.perf_counter()
    res = run_batch(model, model.params(), seeds, steps, every, chunk_steps=every, frames=False,
                    progress=True, desc=f"{fig_name}:{claim}", inspect=inspect)
    pop = res.population
    # Per-seed digest of the final state: the two claims must give bit-identical runs.
    digests = [hashlib.sha256(b"".join(np.ascontiguousarray(np.asarray(state_field(res.state, f))[i]).tobytes()
                                       for f in ("pos", "heading", "ids", "alive", "occ", "trail"))).hexdigest()[:16]
               for i in range(len(seeds))]
    return {"arena": f"arenas/{fig.arena}.png", "obstacle_mode": arena.obstacle_mode, "claim": claim,
            "agents": int(arena.population), "capacity": int(model.static.capacity), "seeds": len(seeds),
            "steps": steps, "checked_every": every, "checks": checks[0], "violations": violations[:50],
            "n_violations": len(violations), "overflow_total": int(np.asarray(res.state.overflow).sum()),
            "population_final_median": float(np.median(pop[:, -1])),
            "population_final_range": [int(pop[:, -1].min()), int(pop[:, -1].max())],
            "final_digests": digests, "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--configs", default="fig5:scatter,fig5:sort,fig7:scatter,fig7:sort")
    ap.add_argument("--out", default="docs/results/invariants.json")
    a = ap.parse_args(argv)
    out = Path(a.out)
    done = json.loads(out.read_text()) if out.exists() else {}
    for cfg in a.configs.split(","):
        key = f"{cfg}:{a.seeds}x{a.steps}/{a.every}"
        if key in done:
            print(f"{key}: kept from {out}")
            continue
        fig_name, claim = cfg.split(":")
        done[key] = run_config(fig_name, claim, list(range(a.seeds)), a.steps, a.every)
        print(json.dumps({key: {k: done[key][k] for k in ("checks", "n_violations", "overflow_total",
                                                              "population_final_median", "wall_s")}}))
        text = json.dumps(done, indent=1)
        write_atomic(out, lambda tmp: Path(tmp).write_text(text))
    bad = sum(v["n_violations"] for v in done.values())
    # Scatter-min and sort-and-claim pick the same winners, so runs of one seed must agree.
    for key, v in done.items():
        fig, claim, run = key.split(":")
        for other, w in done.items():
            o_fig, o_claim, o_run = other.split(":")
            if claim == "sort" and o_claim == "scatter" and o_fig == fig and o_run.split("x")[1] == run.split("x")[1]:
                n = min(len(v["final_digests"]), len(w["final_digests"]))
                same = sum(a == b for a, b in zip(v["final_digests"][:n], w["final_digests"][:n]))
                print(f"{key} vs {other}: {same}/{n} seeds bit-identical at the end")
                bad += n - same
    print(f"{len(done)} configs, {sum(v['checks'] for v in done.values())} batch checks, {bad} violations")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
