"""The planner on arenas nobody drew for it: path found, length ratio, convergence, holding.

    python experiments/planner.py --arenas gen:rooms:0,gen:pillars:1,map:arena2:16:0
        [--max-steps 8000] [--every 100] [--seeds 1] [--scale 1] [--param k=v ...]
        [--until converged|max-steps] [--out results/planner/NAME.json] [--pictures DIR]

Arena specs:

- ``gen:KIND:SEED[:HxW]``: a generated arena (physarum_jax.planner.generate; 160x240 px unless HxW), its
  own two sources;
- ``fig:NAME``: a figure arena of the paper (its first two sources);
- ``map:NAME:K:SEED``: K scenarios of benchmarks/movingai/NAME.map.scen with
  optimal length >= 100, sampled with numpy's default_rng(SEED), all K in one vmapped batch;
- ``genmap:KIND:SEED:D[:HxW[:qK]]``: a generated arena (160x240 px unless HxW) reduced D-fold
  into a Moving AI map (a cell is free iff most of its D x D block is free; obstacles become
  blocked cells), its sources' centres as the query: narrow-corridor maps for a training set
  that no benchmark map is in, and with HxW maps the size of the benchmark's.  With ``qK``
  the query is instead K queries sampled as the benchmark's scenarios are
  (:func:`sample_map_queries`): queries of every length, not only end to end.

For every (arena, query, seed): ``path_found`` and ``length_ratio`` at the readout (plan.py's
rule), ``converged_step``, the population at the start and the end (a blob that never shrank
shows here), and, with ``--until max-steps``, whether the path still holds (a thin network,
metrics.frame_summary) at twice the converged step; ``series`` holds each snapshot's
population, path found and octile ratio.  Prints a summary per arena and overall;
writes every row to JSON.  Choose settings on a training set; report them on a test set.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "movingai"


def arena_batches(spec, scale, source_radius, islands="auto", exposure_min_width=0.0):
    """[(label, arenas, queries)] for one arena spec (one compiled geometry each)."""
    from physarum_jax.planner.plan import Query, query_arenas

    def on_map(path, queries):   # a .map's queries, drawn at the (resolved) scale and islands
        return [(spec, query_arenas(path, queries, source_radius, scale=_scale(scale, path), islands=islands,
                                    exposure_min_width=exposure_min_width), queries)]

    kind, _, rest = spec.partition(":")
    if kind == "gen":
        from physarum_jax.planner.generate import generated_arena
        g, seed, *more = rest.split(":")
        shape = tuple(int(v) for v in more[0].split("x")) if more else (160, 240)
        arenas = [generated_arena(g, int(seed), shape)]
    elif kind == "fig":
        from physarum_jax.model.arena import load_arena
        from physarum_jax.studies.reproduce import FIGURES, arena_path
        arenas = [load_arena(arena_path(FIGURES[rest].arena))]
    elif kind == "genmap":
        g, seed, d, *more = rest.split(":")
        shape = tuple(int(v) for v in more[0].split("x")) if more else (160, 240)
        path, query = _generated_map(g, int(seed), int(d), shape)
        if len(more) > 1:
            from physarum_jax.planner.movingai import read_map
            queries = sample_map_queries(read_map(path), int(more[1].lstrip("q")), int(seed))
        else:
            queries = [query]
        return on_map(path, queries)
    elif kind == "map":
        name, k, seed = rest.split(":")
        return on_map(*sample_queries(name, int(k), int(seed)))
    else:
        raise SystemExit(f"planner: unknown arena spec {spec!r}")
    if islands == "exposure":   # as plan reads a PNG: wall islands as exposure obstacles ("auto": wall at scale 1)
        from physarum_jax.model.arena import wall_islands_as_obstacles
        arenas = [wall_islands_as_obstacles(a) for a in arenas]
    pts = [np.floor(a.source_points()[:2]).astype(int) for a in arenas]
    return [(spec, arenas, [Query(tuple(p[0].tolist()), tuple(p[1].tolist())) for p in pts])]


def sample_queries(name, k, seed):
    """(map path, K Queries) of ``NAME.map.scen`` among the rows with optimal length >= 100,
    sampled with numpy's default_rng(seed) (plan.sample_scenarios, as ``plan --sample``)."""
    from physarum_jax.planner.plan import sample_scenarios
    return BENCH / f"{name}.map", sample_scenarios(BENCH / f"{name}.map.scen", k, seed, 100)


def sample_map_queries(free, k, seed, min_optimal=100, tol=2.0):
    """K Queries on a map drawn the way Moving AI's scenario files are: a random free start,
    an octile optimal length uniform between ``min_optimal`` and the furthest cell reachable
    from that start, and a random goal within ``tol`` of that length (the .scen files hold 10
    queries per 4-cell bucket of optimal length, so lengths are near uniform; we keep those
    >= 100 as for the benchmark's own).  numpy's default_rng(seed); starts whose furthest
    cell is nearer than ``min_optimal`` are drawn again."""
    from physarum_jax.planner.plan import Query
    from physarum_jax.stats.octile import octile_distances
    rng = np.random.default_rng(seed)
    ys, xs = np.nonzero(free)
    out = []
    for _ in range(100 * k):
        if len(out) == k:
            break
        i = int(rng.integers(xs.size))
        d = octile_distances(free, (int(xs[i]), int(ys[i])))
        far = float(d[np.isfinite(d)].max())
        if far < min_optimal:
            continue
        length = rng.uniform(min_optimal, far)
        gy, gx = np.nonzero(np.abs(d - length) <= tol)
        j = int(rng.integers(gx.size))
        opt = float(d[gy[j], gx[j]])
        out.append(Query((int(xs[i]), int(ys[i])), (int(gx[j]), int(gy[j])), int(opt // 4), opt))
    if len(out) < k:
        raise SystemExit(f"planner: could not draw {k} queries of optimal length >= {min_optimal}")
    return out


def _scale(scale, path):
    from physarum_jax.planner.movingai import auto_scale, parse_scale, read_map
    scale = parse_scale(scale)
    return auto_scale(read_map(path)) if scale == "auto" else scale


def _generated_map(kind, seed, d, shape=(160, 240), folder=ROOT / "results" / "planner" / "maps"):
    """Write ``genmap`` KIND:SEED:D[:HxW] as a .map file; returns (path, Query)."""
    from scipy import ndimage

    from physarum_jax.model.arena import HABITABLE, SOURCE
    from physarum_jax.planner.generate import generate
    from physarum_jax.planner.plan import Query
    k = generate(kind, seed, shape)
    h, w = k.shape[0] // d, k.shape[1] // d
    free = np.isin(k, (HABITABLE, SOURCE))[:h * d, :w * d].reshape(h, d, w, d).mean((1, 3)) > 0.5
    lab, _ = ndimage.label(free)
    pts = []
    src, _ = ndimage.label(k == SOURCE, np.ones((3, 3), bool))
    for c in ndimage.center_of_mass(k == SOURCE, src, [1, 2]):
        y, x = int(c[0] // d), int(c[1] // d)
        ys, xs = np.nonzero(free)
        i = np.argmin((ys - y) ** 2 + (xs - x) ** 2)       # the nearest free cell
        pts.append((int(xs[i]), int(ys[i])))
    big = lab == lab[pts[0][1], pts[0][0]]
    free &= big                                             # the sources' own component only
    folder.mkdir(parents=True, exist_ok=True)
    size = "" if shape == (160, 240) else f"_{shape[0]}x{shape[1]}"
    path = folder / f"{kind}_{seed}_d{d}{size}.map"
    rows = ["".join("." if f else "@" for f in row) for row in free]
    path.write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n")
    return path, Query(pts[0], pts[1])


def evaluate(spec, args, params, static):
    from physarum_jax.planner.plan import grow_arenas, run_plans
    out = []
    for label, arenas, queries in arena_batches(spec, args.scale, args.source_radius, args.islands,
                                                 args.exposure_min_width):
        if args.mode == "flow":
            from physarum_jax.flow.run import run_flow
            t0 = time.perf_counter()
            rows, _ = run_flow(arenas, queries, list(range(args.seeds)), args.max_steps, args.every,
                               args.until == "converged", params, progress=not args.quiet, static=static)
            wall = time.perf_counter() - t0
            for r in rows:
                r.update(arena=label, wall_s=wall)
                r.pop("path", None)
            out += rows
            continue
        if args.mode == "grow":
            arenas = grow_arenas(arenas)
        t0 = time.perf_counter()
        rows, res, conv = run_plans(arenas, queries, list(range(args.seeds)), args.max_steps, args.every,
                                    args.until == "converged", params, progress=not args.quiet,
                                    static=static)
        wall = time.perf_counter() - t0
        if args.pictures:
            _pictures(Path(args.pictures), label, arenas, rows, res, conv)
        for b, r in enumerate(rows):
            c = conv.converged[b]
            twice = ratio_twice = None
            if c is not None and args.until == "max-steps":
                k2 = int(np.searchsorted(res.t, 2 * res.t[c]))
                if k2 < len(conv.rows[b]):
                    twice = bool(conv.rows[b][k2]["path_found"])
                    ratio_twice = conv.rows[b][k2]["octile_ratio"] if twice else None
            # Octile ratios (the stopping rule's own) at the convergence and at twice its step:
            # how much the path still straightens after the rule has stopped it.
            r.update(
                arena=label,
                population_start=int(res.population[b, 0]),
                population_end=int(res.population[b, -1]),
                population_peak=int(res.population[b].max()),
                holds_at_twice=twice,
                octile_ratio_converged=None if c is None else conv.rows[b][c]["octile_ratio"],
                octile_ratio_at_twice=ratio_twice,
                wall_s=wall,
                # At the last snapshot: do the sources join if the blob may cross exposure
                # obstacles?  True where the readout's connected is False tells a band that
                # lies over an obstacle it never uncovered from a band that broke.
                connected_over_obstacles=_joined_over_obstacles(res.occ[b, len(conv.rows[b]) - 1], arenas[r["query"]]),
                # Per snapshot (the run's own): to study stopping rules offline.
                series={
                    "t": [int(v) for v in res.t[: len(conv.rows[b])]],
                    "population": [int(f["population"]) for f in conv.rows[b]],
                    "path_found": [bool(f["path_found"]) for f in conv.rows[b]],
                    "octile_ratio": [f["octile_ratio"] if f["path_found"] else None for f in conv.rows[b]],
                },
            )
            r.pop("path", None)
            out.append(r)
    return out


def _joined_over_obstacles(occ, arena):
    from physarum_jax.stats.blob import blob_mask, components, source_components
    lab, _ = components(blob_mask(occ, arena, space=arena.free_space | arena.obstacle))
    c = source_components(lab, arena)[:2]
    return bool(c[0] > 0 and c[0] == c[1])


def _pictures(folder, label, arenas, rows, res, conv, n_panels=8):
    """One montage per run: the blob at n_panels evenly spaced snapshots, titled with the
    step, population and reading (path found / ratio), to look at before believing a ratio.
    The readings are the convergence rule's own (``conv.rows``), not read again."""
    from physarum_jax.io import save_image
    from physarum_jax.runs.viz import frame_rgb, montage, upscale
    from physarum_jax.runs.viz import label as title
    folder.mkdir(parents=True, exist_ok=True)
    for b, r in enumerate(rows):
        a = arenas[r["query"]]
        idx = np.linspace(0, len(conv.rows[b]) - 1, n_panels).round().astype(int)   # the run's own snapshots
        panels = []
        for i in idx:
            f = conv.rows[b][i]
            read = (f"r {f['octile_ratio']:.3f}" if f["path_found"] else
                    f"no path (conn {int(f['connected'])} w {f['width']:.0f} sp {f['spread']:.0f})")
            img = upscale(frame_rgb(a.kind, res.occ[b, i]), max(1, 240 // max(a.shape)))
            panels.append(title(img, f"t={int(res.t[i])} n={int(res.population[b, i])} {read}"))
        name = f"{label.replace(':', '_')}_q{r['query']}_s{r['seed']}.png"
        save_image(folder / name, montage(panels, 4))


def flow_summary(rows):
    """The summary of flow-model rows (flow.run): no agents, an octile ratio of their own."""
    found = [r for r in rows if r["path_found"]]
    conv = [r["converged_step"] for r in rows if r["converged_step"] is not None]
    return {"runs": len(rows), "path_found": len(found) / len(rows),
            "single_path": float(np.mean([r["single_path"] for r in rows])),
            "median_ratio": float(np.median([r["length_ratio"] for r in found])) if found else None,
            "median_octile_ratio": float(np.median([r["octile_ratio"] for r in found])) if found else None,
            "max_octile_ratio": float(max(r["octile_ratio"] for r in found)) if found else None,
            "within_5pct": float(np.mean([bool(r["path_found"] and r["length_ratio"] <= 1.05) for r in rows])),
            "converged": len(conv) / len(rows), "median_converged_step": float(np.median(conv)) if conv else None}


def summary(rows):
    if rows and "octile_ratio" in rows[0]:   # flow-model rows
        return flow_summary(rows)
    found = [r["path_found"] for r in rows]
    ratios = [r["length_ratio"] for r in rows if r["path_found"]]
    conv = [r for r in rows if r["converged_step"] is not None]
    held = [r["holds_at_twice"] for r in conv if r["holds_at_twice"] is not None]
    single = [bool(r["reading"] and r["reading"]["single_path"]) for r in rows]
    pruned = [r["single_path_step"] for r in rows if r.get("single_path_step") is not None]
    return {"runs": len(rows), "path_found": float(np.mean(found)), "single_path": float(np.mean(single)),
            "median_ratio": float(np.median(ratios)) if ratios else None,
            # Read at the last snapshot, not the best one: a path still held where the run ended.
            "path_at_end": float(np.mean([bool(r["final_reading"]["path_found"]) for r in rows])),
            # The route the shortest one: a blob path within 5 % of the optimum.
            "within_5pct": float(np.mean([bool(r["path_found"] and r["length_ratio"] <= 1.05) for r in rows])),
            "median_peak_population": float(np.median([r["population_peak"] for r in rows])),
            "converged": len(conv) / len(rows),
            "median_converged_step": float(np.median([r["converged_step"] for r in conv])) if conv else None,
            "holds_at_twice": float(np.mean(held)) if held else None, "holds_checked": len(held),
            "single_path_ever": len(pruned) / len(rows),
            "median_single_path_step": float(np.median(pruned)) if pruned else None,
            "end_over_start_population": float(np.median([r["population_end"] / r["population_start"]
                                                          for r in rows]))}


def markdown_table(files):
    """Markdown rows (file, arenas, preset, scale, runs, path found, median ratio, converged,
    holds at 2x, end/start population) from JSON files this script wrote."""
    out = ["| file | preset | scale | runs | path found | median ratio | converged | holds at 2x | end/start agents |",
           "|---|---|---|---|---|---|---|---|---|"]
    for f in files:
        d = json.loads(Path(f).read_text())
        c, a = d["command"], d["summary"]["all"]
        n = a["runs"]
        ratio = "-" if a["median_ratio"] is None else f"{a['median_ratio']:.3f}"
        held = (
            "-"
            if a["holds_at_twice"] is None
            else f"{round(a['holds_at_twice'] * a['holds_checked'])}/{a['holds_checked']}"
        )
        out.append(
            f"| {Path(f).stem} | {c.get('preset', '-')} | {c['scale']} | {n} | {round(a['path_found'] * n)}/{n} | "
            f"{ratio} | {round(a['converged'] * n)}/{n} | {held} | {a['end_over_start_population']:.2f} |"
        )
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--table", nargs="+", help="print a Markdown table of these result files and stop")
    ap.add_argument("--arenas")
    ap.add_argument("--max-steps", type=int, default=8000)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--preset", choices=["planner", "paper"], default="planner",
                    help="plan's presets (plan.PRESETS); --scale, --param, --occlusion and --occluders override them")
    ap.add_argument("--mode", choices=["shrink", "grow", "flow"], default=None,
                    help="plan --mode: shrink (the paper's blob) or grow (plan.grow_arenas); default: the preset's")
    ap.add_argument("--scale", default=None, help="lattice px per map cell (k or 1/n), or auto (movingai.auto_scale)")
    ap.add_argument("--source-radius", type=int, default=3)
    ap.add_argument("--islands", choices=["wall", "exposure", "auto"], default=None,
                    help="blocked map cells not joined to the border: wall, exposure obstacles (Fig. 7), or "
                         "auto (exposure at a scale 1/n, else wall); default: the preset's")
    ap.add_argument("--exposure-min-width", type=float, default=0.0,
                    help="with exposure islands: islands thinner than this (lattice px) stay wall")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--occlusion", type=int, default=None,
                    help="Static.occlusion_samples: sensors do not see through walls (0: they do, Jones); "
                         "default: the preset's")
    ap.add_argument("--occluders", choices=["all", "edge"], default=None,
                    help="Static.occluders: what blocks a sensor's view with occlusion on; default: the preset's")
    ap.add_argument("--exposure-window", type=int, default=None,
                    help="Static.exposure_window: an obstacle px is uncovered when no agent is in this window "
                         "round it (paper: 11)")
    ap.add_argument("--adapt-window", type=int, default=None,
                    help="Static.adapt_window: the division / removal neighbourhood (paper: 9); scale the "
                         "division and removal thresholds with --param to match")
    ap.add_argument("--exposure-unit", choices=["px", "obstacle"], default=None,
                    help="Static.exposure_unit: what the window uncovers, each obstacle px (paper) or a whole "
                         "obstacle once any of its px is")
    ap.add_argument("--until", choices=["converged", "max-steps"], default="max-steps")
    ap.add_argument("--out")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--pictures", help="folder for one montage per run")
    args = ap.parse_args(argv)
    if args.table:
        print(markdown_table(args.table))
        return None
    if not args.arenas:
        ap.error("--arenas is required")
    from physarum_jax.planner.plan import resolve
    flow = args.mode == "flow"
    cfg = resolve(args.preset, args.mode, args.scale, args.islands,
                  {k: float(v) for k, v in (p.split("=", 1) for p in args.param)},
                  **({} if flow else {"occlusion_samples": args.occlusion, "occluders": args.occluders}))
    args.scale, args.islands, args.mode = args.scale or str(cfg.scale), cfg.islands, cfg.mode
    params, static = cfg.params, dict(cfg.static)
    if args.exposure_window is not None:
        static["exposure_window"] = args.exposure_window
    if args.adapt_window is not None:
        static["adapt_window"] = args.adapt_window
    if args.exposure_unit is not None:
        static["exposure_unit"] = args.exposure_unit
    rows, table = [], {}
    for spec in args.arenas.split(","):
        got = evaluate(spec, args, params, static)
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
    import sys

    from physarum_jax.errors import InputError
    try:
        main()
    except InputError as e:   # bad map, scenario or query: one line, as the CLI does
        print(f"planner.py: error: {e}", file=sys.stderr)
        sys.exit(2)
