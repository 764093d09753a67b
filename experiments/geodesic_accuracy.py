"""Accuracy and speed of the geodesic optimum against the independent benchmarks.

    python experiments/geodesic_accuracy.py [--benchmarks benchmarks] [--out results/geodesic.json]

Octile: every scenario of every Moving AI map.  Euclidean: every Anya/Polyanya query
(Polyanya's length is the reference; docs/accuracy.md explains why)."""
import argparse
import ast
import json
from pathlib import Path
import time

import numpy as np

from physarum_jax.planner.movingai import read_map, read_scen
from physarum_jax.stats.geodesic import FreeSpace
from physarum_jax.stats.octile import octile_distances


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--benchmarks", default=str(Path(__file__).resolve().parents[1] / "benchmarks"))
    ap.add_argument("--out", default="results/geodesic.json")
    ap.add_argument("--octile-maps", help="comma list of Moving AI map stems (default: all)")
    ap.add_argument("--no-euclidean", action="store_true")
    args = ap.parse_args()
    B = Path(args.benchmarks)
    report = {"octile": {}, "euclidean": {}}
    maps = sorted((B / "movingai").glob("*.map"))
    if args.octile_maps is not None:
        want = set(args.octile_maps.split(",")) - {""}
        maps = [m for m in maps if m.stem in want]
    for mp in maps:
        free = read_map(mp)
        sc = read_scen(mp.with_suffix(".map.scen"))
        t = time.perf_counter()
        errs, cache = [], {}
        for s in sc:
            if s.start not in cache:
                cache = {s.start: octile_distances(free, s.start)}
            errs.append(abs(cache[s.start][s.goal[1], s.goal[0]] - s.optimal))
        report["octile"][mp.stem] = {"queries": len(sc), "max_abs_err": float(max(errs)),
                                     "s_per_query": (time.perf_counter() - t) / len(sc)}
        print(mp.stem, report["octile"][mp.stem], flush=True)
    for name in () if args.no_euclidean else ("AR0500SR", "maze512-2-5", "random512-20-0"):
        fs = FreeSpace(read_map(B / "anyangle" / f"{name}.map"))
        anya = [ln.split(";") for ln in (B / "anyangle" / f"anya_{name}_result.csv").read_text().splitlines()[1:]]
        poly = [ln.split(";") for ln in (B / "anyangle" / f"polyanya_{name}_result.csv").read_text().splitlines()[1:]]
        t0 = time.perf_counter()
        fs.build()
        build = time.perf_counter() - t0
        rel, t = [], time.perf_counter()
        for a, p in zip(anya, poly):
            got = fs.shortest(ast.literal_eval(a[7]), ast.literal_eval(a[8]))[0]
            ref = float(p[7])
            rel.append((got - ref) / ref)
        rel = np.array(rel)
        report["euclidean"][name] = {"queries": len(rel), "max_rel_err": float(rel.max()),
                                     "mean_rel_err": float(rel.mean()), "min_rel_err": float(rel.min()),
                                     "build_s": build, "s_per_query": (time.perf_counter() - t) / len(rel)}
        print(name, report["euclidean"][name], flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
