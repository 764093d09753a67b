"""The planner's benchmark: K scenarios per map on the Moving AI maps in ``benchmarks/``.

    python experiments/plan_benchmark.py [--maps arena2,8room_000,...] [--scenarios 16]
        [--sample-seed 0] [--min-optimum 100] [--preset planner] [--mode grow|shrink|flow]
        [--scale auto|k|1/n] [--seeds 1] [--max-steps 12000] [--every 100] [--max-agents 50000]
        [--rule tero|bonifaci] [--solver direct|cg] [--param NAME=VALUE ...] [--out results/plan_benchmark]

Per map, ``--scenarios`` rows of its ``.scen`` file with an octile optimum of at least
``--min-optimum`` cells are drawn with numpy's ``default_rng(--sample-seed)``
(plan.sample_scenarios, the same rows as ``plan --scen --sample K --sample-seed S
--min-length L``) and run as one ``plan`` batch, each query until its reading has converged
or the step budget is spent, or stopped once its population passes ``--max-agents`` (a blob
that floods the map; 50,000 is above the peak of every query that found a path in
docs/planner.md's table, at most 41,357 agents).  Each map's rows go to ``OUT/NAME.json`` and its picture to
``OUT/NAME.png`` as soon as the map is done; run again, finished maps are read back, so an
interrupted benchmark resumes with the map it was on.  ``OUT/table.md`` and
``OUT/table.json`` hold the table this prints: found, within 5 %, median Euclidean and octile
ratios, single path (of those found), converged, found among the longest half of the queries,
median steps, peak agents (none in flow mode, which has no agents), wall time per query and
the peak resident memory of the map's run (Linux: counted afresh for each map);
where ``benchmarks/anyangle`` holds Anya's any-angle optima for a map, the largest relative
difference between them and this project's optimum on the same queries.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path
import resource
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    from physarum_jax.cli.main import host_devices
    host_devices()   # one XLA:CPU device per core, as plan runs its batches
MAPS = ("arena2", "Berlin_0_512", "maze512-32-9", "8room_000", "random512-10-0", "random512-20-0", "AR0500SR")


def map_files(name):
    """(map, scen) paths of a benchmark map in benchmarks/movingai or benchmarks/anyangle."""
    for folder in ("movingai", "anyangle"):
        m = ROOT / "benchmarks" / folder / f"{name}.map"
        if m.exists():
            return m, m.with_name(m.name + ".scen")
    raise SystemExit(f"plan_benchmark: no map {name!r} in benchmarks/movingai or benchmarks/anyangle")


def anya_optima(name):
    """{(start, goal): any-angle length} from benchmarks/anyangle/anya_NAME_result.csv, or {}."""
    f = ROOT / "benchmarks" / "anyangle" / f"anya_{name}_result.csv"
    if not f.exists():
        return {}
    out = {}
    for line in f.read_text().splitlines()[1:]:
        c = line.split(";")
        if len(c) > 10:
            s, g = (tuple(int(v) for v in c[k].strip("()").split(",")) for k in (7, 8))
            out[(s, g)] = float(c[10])
    return out


def anyangle_check(name, free, queries):
    """Largest relative difference between Anya's any-angle optimum and ours (corner to corner,
    as the .scen coordinates are read by Anya) over the queries Anya's file holds; None if none."""
    anya = anya_optima(name)
    held = [q for q in queries if (q.start, q.goal) in anya]
    if not held:
        return None
    from physarum_jax.stats.geodesic import Geodesic
    geo = Geodesic(free)
    diffs = [abs(geo.shortest(q.start, q.goal)[0] - anya[(q.start, q.goal)]) / anya[(q.start, q.goal)] for q in held]
    return {"queries": len(held), "max_rel_diff": float(max(diffs))}


def optimum_seconds(name, args):
    """Wall seconds per query of the exact optima on the map's own cells: the octile Dijkstra
    and the any-angle visibility-graph solve (its graph built once per map, included)."""
    from physarum_jax.planner.movingai import read_map
    from physarum_jax.planner.plan import sample_scenarios
    from physarum_jax.stats.geodesic import Geodesic
    from physarum_jax.stats.octile import octile_length
    path, scen = map_files(name)
    free = read_map(path)
    queries = sample_scenarios(scen, args.scenarios, args.sample_seed, args.min_optimum)
    t0 = time.perf_counter()
    for q in queries:
        octile_length(free, q.start, q.goal)
    t1 = time.perf_counter()
    geo = Geodesic(free)
    for q in queries:
        geo.shortest((q.start[0] + 0.5, q.start[1] + 0.5), (q.goal[0] + 0.5, q.goal[1] + 0.5))
    t2 = time.perf_counter()
    return {"octile": (t1 - t0) / len(queries), "any_angle": (t2 - t1) / len(queries)}


def reset_peak_rss():
    """Start this map's peak resident memory afresh (Linux: /proc/self/clear_refs, 5 resets
    VmHWM); where that is not possible the peak stays the process's."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def peak_rss_mb():
    """The peak resident memory (MB) since reset_peak_rss: VmHWM, else the process's ru_maxrss."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_map(name, args, cfg):
    from physarum_jax.io import write_json
    from physarum_jax.planner.movingai import auto_scale, read_map
    from physarum_jax.planner.plan import draw_plans, grow_arenas, query_arenas, run_plans, sample_scenarios
    from physarum_jax.stats.report import json_safe
    path, scen = map_files(name)
    reset_peak_rss()
    free = read_map(path)
    queries = sample_scenarios(scen, args.scenarios, args.sample_seed, args.min_optimum)
    scale = auto_scale(free) if cfg.scale == "auto" else cfg.scale
    arenas = query_arenas(path, queries, 3, free=free, scale=scale, islands=cfg.islands)
    if cfg.mode == "grow":
        arenas = grow_arenas(arenas)
    t0 = time.perf_counter()
    if cfg.mode == "flow":
        from physarum_jax.flow.run import draw_flow, run_flow
        rows, res = run_flow(arenas, queries, list(range(args.seeds)), args.max_steps, args.every, True,
                             cfg.params, progress=not args.quiet, static=cfg.static,
                             checkpoint_dir=Path(args.out) / f"{name}.checkpoint")
        wall = time.perf_counter() - t0
        draw_flow(Path(args.out) / f"{name}.png", arenas, rows, res)
    else:
        rows, res, _ = run_plans(arenas, queries, list(range(args.seeds)), args.max_steps, args.every, True,
                                 cfg.params, progress=not args.quiet, static=cfg.static,
                                 checkpoint_dir=Path(args.out) / f"{name}.checkpoint",
                                 max_agents=args.max_agents or None)
        wall = time.perf_counter() - t0
        draw_plans(Path(args.out) / f"{name}.png", arenas, rows, res)
    peak = peak_rss_mb()   # the plan's own, before the optimum is timed apart
    for r in rows:
        r.pop("path", None)
        r.pop("optimal_path", None)
    out = {"map": name, "scale": scale, "lattice": list(arenas[0].shape), "wall_s": wall,
           "optimum_s_per_query": optimum_seconds(name, args),
           "peak_rss_mb": peak,
           "anyangle_check": anyangle_check(name, free, queries), "rows": rows}
    write_json(Path(args.out) / f"{name}.json", json_safe({"config": config_key(args, cfg), **out}))
    return out


def config_key(args, cfg):
    """What a finished map's result depends on: read back only where it is the same."""
    return {"scenarios": args.scenarios, "sample_seed": args.sample_seed, "min_optimum": args.min_optimum,
            "seeds": args.seeds, "max_steps": args.max_steps, "every": args.every, "preset": cfg.preset,
            "mode": cfg.mode, "params": cfg.params, "static": cfg.static, "scale": str(cfg.scale),
            "islands": cfg.islands, "max_agents": None if cfg.mode == "flow" else (args.max_agents or None)}


def reusable(d, key):
    """Whether a finished map's result ``d`` is the one ``key`` would compute: the same config,
    or one that differs only in the agent cap where no run of ``d`` was capped and none passes
    the new cap (a cap that is never passed changes nothing)."""
    if d is None:
        return False
    have, want = dict(d["config"]), dict(key)
    cap, new_cap = have.pop("max_agents", None), want.pop("max_agents")
    if have != want:
        return False
    if cap == new_cap:
        return True
    return all(r.get("capped_step") is None and (new_cap is None or r["peak_population"] <= new_cap)
               for r in d["rows"])


def map_row(d):
    rows = d["rows"]
    n = len(rows)
    found = [r for r in rows if r["path_found"]]
    ratios = [r["length_ratio"] for r in found if r["length_ratio"] is not None]
    by_length = sorted(rows, key=lambda r: r["octile_optimum"])
    long = by_length[n // 2:]
    peaks = [r["peak_population"] for r in rows if r["peak_population"] is not None]   # none in flow mode
    from physarum_jax.planner.plan import octile_ratio
    octile = [octile_ratio(r) for r in found if octile_ratio(r) is not None]
    return {"map": d["map"], "scale": d["scale"], "queries": n, "found": len(found),
            "within_5pct": sum(1 for r in found if r["length_ratio"] is not None and r["length_ratio"] <= 1.05),
            "median_ratio": float(np.median(ratios)) if ratios else None,
            "median_octile_ratio": float(np.median(octile)) if octile else None,
            "median_steps": float(np.median([r["steps_run"] for r in rows])),
            "single_path": sum(1 for r in found if r["single_path"]),
            "converged": sum(1 for r in rows if r["converged_step"] is not None),
            "capped": sum(1 for r in rows if r.get("capped_step") is not None),
            "long_queries": len(long), "long_found": sum(1 for r in long if r["path_found"]),
            "peak_agents_median": float(np.median(peaks)) if peaks else None,
            "peak_agents_max": int(max(peaks)) if peaks else None,
            "wall_s_per_query": d["wall_s"] / n, "anyangle_check": d["anyangle_check"],
            "optimum_s_per_query": d.get("optimum_s_per_query"), "peak_rss_mb": d.get("peak_rss_mb")}


def markdown(table):
    head = ("| map | scale | found | within 5 % | median ratio | median octile ratio | single path (of found) | "
            "converged | longest half found | capped | median steps | peak agents, median (max) | wall s / query | "
            "peak memory, GB | any-angle optimum vs Anya |")
    out = [head, "|" + "---|" * 15]
    for t in table:
        n = t["queries"]
        ratio = "-" if t["median_ratio"] is None else f"{t['median_ratio']:.3f}"
        octile = "-" if t.get("median_octile_ratio") is None else f"{t['median_octile_ratio']:.4f}"
        peaks = "-" if t["peak_agents_median"] is None else f"{t['peak_agents_median']:,.0f} ({t['peak_agents_max']:,})"
        mem = "-" if t.get("peak_rss_mb") is None else f"{t['peak_rss_mb'] / 1024:.1f}"
        aa = "-" if t["anyangle_check"] is None else \
            f"{t['anyangle_check']['max_rel_diff']:.1e} ({t['anyangle_check']['queries']} queries)"
        out.append(f"| `{t['map']}` | {t['scale']:g} | {t['found']}/{n} | {t['within_5pct']}/{n} | {ratio} | "
                   f"{octile} | "
                   f"{t['single_path']}/{t['found']} | {t['converged']}/{n} | {t['long_found']}/{t['long_queries']} | "
                   f"{t['capped']}/{n} | {t.get('median_steps', float('nan')):.0f} | "
                   f"{peaks} | {t['wall_s_per_query']:.0f} | {mem} | {aa} |")
    return "\n".join(out)


def compare(folders):
    """A side-by-side table of finished benchmark folders (one per model or preset): per map,
    each folder's row, and the exact optimum's own solve time."""
    out = ["| map | mode | scale | found | within 5 % | median ratio | median octile ratio | single path (of found) "
           "| median steps | wall s / query | peak memory, GB | exact optimum s / query (octile, any-angle) |",
           "|" + "---|" * 12]
    for name in MAPS:
        for folder in folders:
            f = Path(folder) / f"{name}.json"
            if not f.exists():
                continue
            d = json.loads(f.read_text())
            t = map_row(d)
            n, opt = t["queries"], d.get("optimum_s_per_query")
            for other in folders:   # the same queries timed in another folder's run of this map
                g = Path(other) / f"{name}.json"
                if opt is None and g.exists():
                    e = json.loads(g.read_text())
                    if e["config"]["scenarios"] == d["config"]["scenarios"] and \
                            e["config"]["sample_seed"] == d["config"]["sample_seed"] and \
                            e["config"]["min_optimum"] == d["config"]["min_optimum"]:
                        opt = e.get("optimum_s_per_query")
            if opt is None:   # a map finished before the optimum was timed: time it on its queries
                c = d["config"]
                opt = optimum_seconds(name, argparse.Namespace(scenarios=c["scenarios"], sample_seed=c["sample_seed"],
                                                               min_optimum=c["min_optimum"]))
            ratio = "-" if t["median_ratio"] is None else f"{t['median_ratio']:.3f}"
            octile = "-" if t["median_octile_ratio"] is None else f"{t['median_octile_ratio']:.4f}"
            o = "-" if opt is None else f"{opt['octile']:.2f}, {opt['any_angle']:.2f}"
            mem = "-" if d.get("peak_rss_mb") is None else f"{d['peak_rss_mb'] / 1024:.1f}"
            out.append(f"| `{name}` | {d['config']['mode']} | {t['scale']:g} | {t['found']}/{n} | "
                       f"{t['within_5pct']}/{n} | {ratio} | {octile} | {t['single_path']}/{t['found']} | "
                       f"{t['median_steps']:,.0f} | {t['wall_s_per_query']:.0f} | {mem} | {o} |")
    return "\n".join(out)


def conditions(args):
    """When, where and from what the table was made (manifest.environment: versions, commit,
    machine, devices)."""
    from physarum_jax.runs.manifest import environment
    env = environment()
    return {"commit": (env["git_commit"] or "")[:7] or None, "date": datetime.date.today().isoformat(),
            "jax": env["versions"].get("jax"), "machine": f"{env['cpu']}, {env['cores']} cores, "
            f"{env['device_count']} XLA devices", "command": " ".join(sys.argv), "environment": env}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", default=",".join(MAPS), help="comma list of benchmark map names")
    ap.add_argument("--scenarios", type=int, default=16, help="scenarios per map")
    ap.add_argument("--sample-seed", type=int, default=0, help="seed of numpy's default_rng for the sample")
    ap.add_argument("--min-optimum", type=float, default=100.0, help="least octile optimum of a scenario, cells")
    ap.add_argument("--preset", default="planner", help="plan's preset (plan.PRESETS)")
    ap.add_argument("--mode", choices=["grow", "shrink", "flow"], default=None, help="default: the preset's")
    ap.add_argument("--scale", default=None, help="lattice scale (plan --scale); default: the preset's (flow: 1)")
    ap.add_argument("--rule", choices=["tero", "bonifaci"], default=None, help="flow mode's rule (plan --rule)")
    ap.add_argument("--solver", choices=["direct", "cg"], default=None, help="flow mode's solver (plan --solver)")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per query")
    ap.add_argument("--max-steps", type=int, default=None, help="step budget per query (default 12000; flow: 400)")
    ap.add_argument("--every", type=int, default=None, help="snapshot interval (default 100; flow: 5)")
    ap.add_argument("--max-agents", type=int, default=50000,
                    help="stop a query whose population passes this (plan --max-agents; 0: no cap)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", default=str(ROOT / "results" / "plan_benchmark"))
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--compare", nargs="+", metavar="DIR",
                    help="print a side-by-side table of these finished benchmark folders and stop")
    args = ap.parse_args(argv)
    if args.compare:
        print(compare(args.compare))
        return None
    from physarum_jax.planner.plan import resolve
    params = {k: float(v) for k, v in (p.split("=", 1) for p in args.param)}
    cfg = resolve(args.preset, args.mode, args.scale, params=params, rule=args.rule, solver=args.solver)
    flow = cfg.mode == "flow"
    args.max_steps = args.max_steps or (400 if flow else 12000)
    args.every = args.every or (5 if flow else 100)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    table = []
    for name in args.maps.split(","):
        f = Path(args.out) / f"{name}.json"
        d = json.loads(f.read_text()) if f.exists() else None
        if not reusable(d, json.loads(json.dumps(config_key(args, cfg)))):
            d = run_map(name, args, cfg)
        if d.get("optimum_s_per_query") is None:   # a map finished before the optimum was timed
            d["optimum_s_per_query"] = optimum_seconds(name, args)
        table.append(map_row(d))
        print(json.dumps(table[-1]), flush=True)
    md = markdown(table)
    info = conditions(args)
    (Path(args.out) / "table.md").write_text(md + "\n")
    (Path(args.out) / "table.json").write_text(json.dumps({"conditions": info, "config": config_key(args, cfg),
                                                           "maps": table}, indent=1) + "\n")
    print(md)
    return table


if __name__ == "__main__":
    from physarum_jax.errors import InputError
    try:
        main()
    except InputError as e:   # a bad map, scenario or parameter: one line, as the CLI does
        print(f"plan_benchmark.py: error: {e}", file=sys.stderr)
        sys.exit(2)
