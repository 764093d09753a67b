"""The planner on arenas it was not drawn for: path found, length ratio, convergence, holding.

    python experiments/planner.py --arenas gen:rooms:0,gen:pillars:1,map:arena2:16:0
        [--max-steps 8000] [--every 100] [--seeds 1] [--scale 1] [--param k=v ...]
        [--until converged|max-steps] [--out results/planner/NAME.json]

Arena specs:

- ``gen:KIND:SEED``: a generated arena (physarum_jax.generate), its own two sources;
- ``fig:NAME``: a figure arena of the paper (its first two sources);
- ``map:NAME:K:SEED``: K scenarios of ../shared/benchmarks/movingai/NAME.map.scen with
  optimal length >= 100, sampled with numpy's default_rng(SEED), all K in one vmapped batch.

For every (arena, query, seed): ``path_found`` and ``length_ratio`` at the readout (plan.py's
rule), ``converged_step``, the population at the start and the end (a blob that never shrank
shows here), and, with ``--until max-steps``, whether the path still holds (a thin network,
metrics.frame_summary) at twice the converged step.  Prints a summary per arena and overall;
writes every row to JSON.  Choose settings on a training set; report them on a test set.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT.parent / "shared" / "benchmarks" / "movingai"


def arena_batches(spec, scale, source_radius):
    """[(label, arenas, queries)] for one arena spec (one compiled geometry each)."""
    from physarum_jax.plan import Query, query_arenas
    kind, _, rest = spec.partition(":")
    if kind == "gen":
        from physarum_jax.generate import generated_arena
        g, seed = rest.split(":")
        arenas = [generated_arena(g, int(seed))]
    elif kind == "fig":
        from physarum_jax.arena import load_arena
        from physarum_jax.reproduce import FIGURES, arena_path
        arenas = [load_arena(arena_path(FIGURES[rest].arena))]
    elif kind == "map":
        from physarum_jax.movingai import read_scen
        name, k, seed = rest.split(":")
        rows = [r for r in read_scen(BENCH / f"{name}.map.scen") if r.optimal >= 100]
        pick = sorted(np.random.default_rng(int(seed)).choice(len(rows), min(int(k), len(rows)), replace=False))
        queries = [Query(rows[i].start, rows[i].goal, rows[i].bucket, rows[i].optimal) for i in pick]
        return [(spec, query_arenas(BENCH / f"{name}.map", queries, source_radius, scale=scale), queries)]
    else:
        raise SystemExit(f"planner: unknown arena spec {spec!r}")
    pts = [np.floor(a.source_points()[:2]).astype(int) for a in arenas]
    return [(spec, arenas, [Query(tuple(p[0].tolist()), tuple(p[1].tolist())) for p in pts])]


def evaluate(spec, args, params):
    from physarum_jax.plan import run_plans
    out = []
    for label, arenas, queries in arena_batches(spec, args.scale, args.source_radius):
        t0 = time.perf_counter()
        rows, res, conv = run_plans(arenas, queries, list(range(args.seeds)), args.max_steps, args.every,
                                    args.until == "converged", params, progress=not args.quiet)
        wall = time.perf_counter() - t0
        for b, r in enumerate(rows):
            c = conv.converged[b]
            twice = None
            if c is not None and args.until == "max-steps":
                k2 = int(np.searchsorted(res.t, 2 * res.t[c]))
                twice = bool(conv.rows[b][k2]["path_found"]) if k2 < len(res.t) else None
            r.update(arena=label, population_start=int(res.population[b, 0]),
                     population_end=int(res.population[b, -1]), holds_at_twice=twice, wall_s=wall)
            r.pop("path", None)
            out.append(r)
    return out


def summary(rows):
    found = [r["path_found"] for r in rows]
    ratios = [r["length_ratio"] for r in rows if r["path_found"]]
    conv = [r for r in rows if r["converged_step"] is not None]
    held = [r["holds_at_twice"] for r in conv if r["holds_at_twice"] is not None]
    return {"runs": len(rows), "path_found": float(np.mean(found)),
            "median_ratio": float(np.median(ratios)) if ratios else None,
            "converged": len(conv) / len(rows),
            "median_converged_step": float(np.median([r["converged_step"] for r in conv])) if conv else None,
            "holds_at_twice": float(np.mean(held)) if held else None, "holds_checked": len(held),
            "end_over_start_population": float(np.median([r["population_end"] / r["population_start"]
                                                          for r in rows]))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arenas", required=True)
    ap.add_argument("--max-steps", type=int, default=8000)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--scale", type=int, default=1)
    ap.add_argument("--source-radius", type=int, default=3)
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--until", choices=["converged", "max-steps"], default="max-steps")
    ap.add_argument("--out")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    params = {k: float(v) for k, v in (p.split("=", 1) for p in args.param)}
    rows, table = [], {}
    for spec in args.arenas.split(","):
        got = evaluate(spec, args, params)
        rows += got
        table[spec] = summary(got)
        print(json.dumps({"arena": spec, **table[spec]}), flush=True)
    table["all"] = summary(rows)
    print(json.dumps({"arena": "all", **table["all"]}), flush=True)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"command": vars(args), "summary": table, "rows": rows}, indent=1,
                                             default=float))
    return table


if __name__ == "__main__":
    main()
