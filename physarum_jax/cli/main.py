"""Command line: ``physarum-jax run | plan | optimum | reproduce | bench | sweep | study | tune | cache``."""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import sys

import numpy as np

from ..errors import INTERRUPTED, FaultError, InputError
from ..io import OutputLock, check_out


def _param_pairs(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise InputError("--param", f"expected NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise InputError("--param", f"value of {k!r} is not a number: {v!r}") from None
        if not math.isfinite(out[k.strip()]):
            raise InputError("--param", f"value of {k!r} must be finite, got {v!r}")
    from ..model.params import INT_PARAMS
    return {k: int(v) if k in INT_PARAMS and v == int(v) else v for k, v in out.items()}


def _write_manifest(out, inputs, params, seeds, steps, **extra):
    from ..io import write_json
    from ..runs.manifest import make_manifest
    write_json(Path(out) / "manifest.json", make_manifest(" ".join(["physarum-jax", *sys.argv[1:]]), inputs,
                                                          params, seeds, steps, **extra))


def _warn_late_events(arena, steps):
    """One line on stderr for sidecar events scheduled after the run's last step."""
    late = sorted({ev["step"] for ev in arena.events if ev["step"] > steps})
    if late:
        where = arena.sidecar or arena.path
        print(f"physarum-jax: warning: {where}: event(s) at step {', '.join(map(str, late))} come after the last "
              f"step ({steps}) and will not happen", file=sys.stderr)


def _warn_no_removal(arena, params, window, how):
    """One line on stderr where the lattice leaves no window that can hold more agents than
    ``removal_max``: removal then never fires, so the blob cannot thin."""
    rmax, rmin = float(params.removal_max), float(params.removal_min)
    room = arena.window_room(window)
    if rmin <= 0 and room <= rmax:
        print(f"physarum-jax: warning: {arena.path}: no {window}x{window} window holds more than {room} passable px, "
              f"so no agent is ever removed (removal_max = {rmax:g}) and the blob cannot thin; {how}",
              file=sys.stderr)


def _timing(res):
    """Wall seconds compiling and running (compiling is near 0 from a warm compilation cache)."""
    return {k: round(float(v), 3) for k, v in getattr(res, "timing", {}).items()}


def _check_occlusion(n):
    from ..model.params import MAX_OCCLUSION_SAMPLES
    if n is not None and not 0 <= n <= MAX_OCCLUSION_SAMPLES:
        raise InputError("--occlusion", f"must be 0..{MAX_OCCLUSION_SAMPLES} samples per ray (0: sensors see "
                                        f"through walls), got {n}")


def _restart(out, args):
    """``--restart``: discard the folder's checkpoint before running."""
    if getattr(args, "restart", False):
        from ..runs.checkpoint import discard
        discard(out)


def load_any_arena(path, args):
    """An arena from a PNG (+ sidecar) or a Moving AI .map (with --start/--goal cells)."""
    kw = dict(obstacle_mode=getattr(args, "obstacle_mode", None), coverage=getattr(args, "coverage", None),
              population=getattr(args, "population", None), density=getattr(args, "density", None))
    if str(path).endswith(".map"):
        from ..planner.movingai import map_arena
        s = getattr(args, "start", None)
        g = getattr(args, "goal", None)
        if not (s and g):
            raise InputError(path, "a .map arena needs --start X,Y and --goal X,Y cells for its two sources")
        if getattr(args, "sidecar", None):
            raise InputError("--sidecar", "is for PNG arenas; a .map takes --population/--density and --param")
        from ..planner.movingai import parse_xy

        def cell(text, flag):   # a map's query is a cell: integers only
            xy = parse_xy(text, flag)
            if any(v != int(v) for v in xy):
                raise InputError(flag, f"a .map query is a cell, X,Y integers; got {text!r}")
            return tuple(int(v) for v in xy)
        s, g = cell(s, "--start"), cell(g, "--goal")
        kw = {k: v for k, v in kw.items() if v is not None}
        r = getattr(args, "source_radius", None)
        if r is not None and not (0 <= r <= 32):
            raise InputError("--source-radius", f"must be in 0..32 px, got {r}")
        return map_arena(path, s, g, **({} if r is None else {"source_radius": r}), **kw)
    for flag in ("start", "goal", "source_radius"):
        if getattr(args, flag, None) is not None:
            raise InputError(
                f"--{flag.replace('_', '-')}", "is for .map arenas; a PNG arena's sources are its white pixels"
            )
    from ..model.arena import load_arena
    return load_arena(path, getattr(args, "sidecar", None), **kw)


def cmd_run(args):
    from ..model.params import params_to_dict
    from ..model.step import Model
    from ..runs.batch import run_batch
    from ..runs.manifest import arena_inputs
    from ..stats.report import seed_metrics, write_metrics, write_pictures

    check_out(args.out)
    for flag, v in (("--steps", args.steps), ("--seeds", args.seeds), ("--chunk", args.chunk)):
        if v < 1:
            raise InputError(flag, f"must be >= 1, got {v}")
    from ..model.rng import MAX_SEEDS
    if args.seeds > MAX_SEEDS:
        raise InputError("--seeds", f"at most {MAX_SEEDS} in one command, got {args.seeds}; "
                         "use a sweep spec's seed list")
    if args.every < 0:
        raise InputError("--every", f"must be >= 0 (0: steps/50), got {args.every}")
    if not 0 <= args.seed0 <= 2**31 - 1 - args.seeds:
        raise InputError("--seed0", f"seeds must lie in 0..2**31-1, got first seed {args.seed0}")
    arena = load_any_arena(args.arena, args)
    _warn_late_events(arena, args.steps)
    if args.until == "converged" and (arena.n_sources < 2 or args.engine == "sequential"):
        raise InputError("--until", "converged needs two sources and the parallel engine")
    every = args.every or max(1, args.steps // 50)
    if args.steps % every:
        raise InputError("--every", f"{every} does not divide --steps {args.steps}")
    _check_occlusion(args.occlusion)
    if args.occlusion and args.engine == "sequential":
        raise InputError("--occlusion", "the sequential engine is Jones's update, whose sensors see through walls")
    model = Model.build(arena, claim=args.claim, occlusion_samples=args.occlusion, occluders=args.occluders)
    overrides = _param_pairs(args.param)
    params = model.params(overrides, "--param")
    _warn_no_removal(arena, params, model.static.adapt_window, "draw the arena larger")
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    if args.engine == "sequential":
        from ..runs.reference import has_compiler, run_sequential
        if not has_compiler():
            raise InputError("--engine", "the sequential engine needs numba: pip install -e '.[reference]'")
    out = Path(args.out)
    from ..stats.metrics import ArenaOptimum
    opt = ArenaOptimum(arena)
    with OutputLock(out):
        _restart(out, args)
        if args.engine == "sequential":
            res = run_sequential(arena, seeds, args.steps, every, overrides, progress=not args.quiet,
                                 workers=os.cpu_count() or 1)
        else:
            conv = None
            if args.until == "converged":
                from ..planner.plan import Convergence
                conv = Convergence([opt] * len(seeds), [(0, 1)] * len(seeds))
            res = run_batch(model, params, seeds, args.steps, every, chunk_steps=args.chunk,
                            progress=not args.quiet, checkpoint_dir=out / "checkpoint",
                            until=None if conv is None else conv.update, compaction=args.compaction == "on")
        rows = seed_metrics(res, opt)
        if args.until == "converged":
            for b, (r, c) in enumerate(zip(rows, conv.converged)):
                # The stopping rule's converged_step (plan's), and where the run stopped.
                r.update(converged_step=None if c is None else int(res.t[c]), steps_run=res.steps_run(b))
        write_pictures(out, arena, res)
        write_metrics(out, rows)
        _write_manifest(out, arena_inputs(arena), params_to_dict(params), seeds, args.steps,
                        engine=args.engine, static=repr(model.static), timing=_timing(res))
    brief = [{k: r.get(k) for k in ("seed", "final_population", "path_found", "length_ratio", "n_loops")}
             for r in rows]
    print(json.dumps(brief))
    if _timing(res):
        print("compile {compile_s:.1f} s, run {run_s:.1f} s".format(**{"compile_s": 0.0, "run_s": 0.0, **_timing(res)}))
    print(f"wrote {out}/metrics.json, final.png, montage.png, run.gif")


def cmd_plan(args):
    from ..io import write_json
    from ..model.params import params_to_dict
    check_out(args.out)
    from ..planner.plan import Query, draw_plans, query_arenas, read_queries, run_plans, summarise
    from ..stats.report import json_safe

    for flag, v, lo in (("--seeds", args.seeds, 1), ("--max-steps", args.max_steps, 1), ("--every", args.every, 1),
                        ("--sample", args.sample or 1, 1)):
        if v < lo:
            raise InputError(flag, f"must be >= {lo}, got {v}")
    from ..model.rng import MAX_SEEDS
    if args.seeds > MAX_SEEDS:
        raise InputError("--seeds", f"at most {MAX_SEEDS} in one command, got {args.seeds}")
    if args.max_steps % args.every:
        raise InputError("--every", f"{args.every} does not divide --max-steps {args.max_steps}")
    r = args.source_radius
    if not 0 <= r <= 32:
        raise InputError("--source-radius", f"must be in 0..32 px, got {r}")
    path = Path(args.arena)
    kw = {k: v for k, v in (("population", args.population), ("density", args.density)) if v is not None}
    from ..planner.plan import grow_arenas, pick_shortest, resolve, summarise_picks
    _check_occlusion(args.occlusion)
    cfg = resolve(args.preset, args.mode, args.scale, args.islands, _param_pairs(args.param),
                  occlusion_samples=args.occlusion, occluders=args.occluders)
    mode, islands, scale, static = cfg.mode, cfg.islands, cfg.scale, cfg.static
    if mode == "grow" and kw:
        raise InputError("--population" if "population" in kw else "--density",
                         "grow mode's initial blob fills the start disc; --population/--density are for shrink mode")
    if scale != 1 and not str(path).endswith(".map"):
        if args.scale is not None:
            raise InputError("--scale", "is for .map arenas; draw a PNG arena at the size you want")
        scale = 1
    if str(path).endswith(".map"):
        from ..planner.movingai import auto_scale, read_map
        free = read_map(path)
        kw["scale"] = auto_scale(free) if scale == "auto" else scale
        queries = read_queries(args)
        arenas = query_arenas(path, queries, r, free=free, islands=islands, **kw)
    else:
        if args.start or args.goal or args.scen:
            raise InputError(path, "a PNG arena's own sources are its query; --start/--goal/--scen are for .map files")
        from ..model.arena import load_arena, wall_islands_as_obstacles
        a = load_arena(path, **kw)
        if islands == "exposure":   # "auto" on a PNG (drawn at scale 1) keeps walls, as on a .map
            a = wall_islands_as_obstacles(a)
        if a.n_sources < 2:
            raise InputError(path, f"plan needs two sources, the arena has {a.n_sources}")
        pts = np.floor(a.source_points()).astype(int)
        queries, arenas = [Query(tuple(pts[0].tolist()), tuple(pts[1].tolist()))], [a]
    if mode == "grow":
        arenas = grow_arenas(arenas)
    overrides = cfg.params
    from ..model.params import Static, make_params
    # Every query's parameters (and grow mode's field) checked before anything is written.
    params = [make_params(a, overrides, "--param") for a in arenas]
    _warn_no_removal(arenas[0], params[0], static.get("adapt_window", Static.adapt_window),
                     "try a larger --scale" if str(path).endswith(".map") else "draw the arena larger")
    out = Path(args.out)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    with OutputLock(out):
        _restart(out, args)
        rows, res, _ = run_plans(arenas, queries, seeds, args.max_steps, args.every, args.until == "converged",
                                 overrides, progress=not args.quiet, checkpoint_dir=out / "checkpoint",
                                 static=static)
        summary = summarise(rows)
        if args.pick == "shortest":
            picks = pick_shortest(rows)
            summary["picked"] = summarise_picks(picks)
            write_json(out / "picks.json", json_safe(picks))
        write_json(out / "plans.json", json_safe(rows))
        write_json(out / "summary.json", json_safe(summary))
        draw_plans(out / "plans.png", arenas, rows, res)
        _write_manifest(out, [path, args.scen], params_to_dict(params[0]), seeds,
                        args.max_steps, queries=[[list(q.start), list(q.goal)] for q in queries],
                        until=args.until, source_radius=r, preset=args.preset, mode=mode, pick=args.pick,
                        scale=kw.get("scale", 1), islands=islands, **static)
    print(json.dumps({k: v for k, v in json_safe(summary).items() if k != "buckets"}))
    print(f"wrote {out}/plans.json, {'picks.json, ' if args.pick else ''}summary.json, plans.png")


def cmd_optimum(args):
    from ..stats.geodesic import Geodesic, octile_length

    path = Path(args.arena)
    if str(path).endswith(".map"):
        from ..planner.movingai import read_map
        free = read_map(path)
        corner = True   # Moving AI convention: octile between cell centres, any-angle between corners
    else:
        from ..model.arena import load_arena
        arena = load_arena(path)
        free = arena.free_space | (arena.sources > 0)
        corner = False
    queries = []
    if args.scen:
        from ..planner.movingai import read_scen
        queries = [(s.start, s.goal) for s in read_scen(args.scen)]
    elif args.start or args.goal:
        if not (args.start and args.goal):
            raise InputError("--start/--goal", "give both --start X,Y and --goal X,Y")
        from ..planner.movingai import parse_xy
        queries = [(parse_xy(args.start, "--start"), parse_xy(args.goal, "--goal"))]
    elif not str(path).endswith(".map"):
        pts = arena.source_points()
        queries = [((pts[0][0] - 0.5, pts[0][1] - 0.5), (pts[1][0] - 0.5, pts[1][1] - 0.5))] if len(pts) >= 2 else []
    if not queries:
        raise InputError(path, "nothing to measure: give --start X,Y --goal X,Y or --scen FILE")
    geo = Geodesic(free)
    h, w = free.shape
    out = []
    for s, g in queries:
        for name, p in (("start", s), ("goal", g)):
            if not (0 <= p[0] < w and 0 <= p[1] < h) or not free[int(p[1]), int(p[0])]:
                raise InputError(args.scen or f"--{name}", f"{name} {p} is not a free cell of {path}")
        oct_ = octile_length(free, (int(s[0]), int(s[1])), (int(g[0]), int(g[1])))
        # Any-angle between corner points (x, y) for .map files, cell centres for arenas.
        off = 0.0 if corner else 0.5
        eu, _ = geo.shortest((s[0] + off, s[1] + off), (g[0] + off, g[1] + off))
        row = {"start": list(s), "goal": list(g), "octile": oct_, "euclidean": eu}
        if not math.isfinite(oct_):   # JSON has no Infinity
            row.update(octile=None, euclidean=None, reason="start and goal are not connected")
        out.append(row)
    print(json.dumps(out, indent=None if len(out) > 1 else 1))


class _UsageError(Exception):
    pass


class _Help(argparse.HelpFormatter):
    """Help that shows a flag's default where it has a real one (not None or False)."""

    def _get_help_string(self, action):
        h = action.help or ""
        d = action.default
        if not (d is None or d is False or d is argparse.SUPPRESS) and "%(default)" not in h and \
                "default" not in h and action.option_strings:
            h += " (default: %(default)s)"
        return h


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line with a hint, not argparse's usage block; help shows defaults."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", _Help)
        super().__init__(*args, **kw)

    def error(self, message):
        raise _UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")




def _int(text):
    """An integer flag's value: every count, step and seed ends up in an int32 (or below)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if not -2 ** 31 < v < 2 ** 31:
        raise argparse.ArgumentTypeError(f"{text} is beyond the 32-bit integer range")
    return v


UNTIL = ("steps", "converged")   # run and plan: run every step of the budget, or stop once converged


def _until(text):
    """``--until``: one vocabulary for run and plan; plan's older ``max-steps`` still reads as ``steps``."""
    if text == "max-steps":
        print("physarum-jax: warning: --until max-steps is now --until steps", file=sys.stderr)
        return "steps"
    return text


def _version():
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("physarum-jax")
    except PackageNotFoundError:   # run from a source tree that is not installed
        return "unknown"


def build_parser():
    p = _Parser(prog="physarum-jax", description=__doc__.replace("``", ""),
                                epilog="physarum-jax --host-devices N CMD ... shards batches over N CPU devices "
                                       "(one run per device; a larger batch runs in groups of N)")
    p.add_argument("--version", action="version", version=f"physarum-jax {_version()}")
    p.add_argument("--host-devices", metavar="N",
                   help="split the CPU into N XLA devices (accepted anywhere; default: one per core)")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="several processes (jax.distributed): process 0's address; with --num-processes and "
                        "--process-id, accepted anywhere; each process runs the same command (docs/cli.md)")
    p.add_argument("--num-processes", metavar="N", help="several processes: how many")
    p.add_argument("--process-id", metavar="K", help="several processes: this one's rank, 0 .. N-1")
    sub = p.add_subparsers(dest="cmd", required=True)

    r = sub.add_parser("run", help="run K seeds of one arena as a vmapped batch",
                       epilog="example: physarum-jax run arenas/fig1.png --steps 5000 --seeds 4 --out runs/fig1")
    r.add_argument("arena", help="arena PNG (with optional <stem>.toml sidecar) or Moving AI .map")
    r.add_argument("--steps", type=_int, default=5000, help="steps per run")
    r.add_argument("--seeds", type=_int, default=4, help="number of seeds (run as one batch)")
    r.add_argument("--seed0", type=_int, default=0, help="first seed")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--every", type=_int, default=0, help="snapshot interval (default steps/50)")
    r.add_argument("--chunk", type=_int, default=1000, help="steps per compiled chunk (progress, checkpoints)")
    r.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a model parameter")
    r.add_argument("--population", type=_int, help="initial agents (overrides the sidecar)")
    r.add_argument("--density", type=float, help="initial agents as a fraction of the coverable cells")
    r.add_argument(
        "--obstacle-mode", choices=["exposure", "solid"], help="obstacles repel once uncovered, or are walls"
    )
    r.add_argument("--coverage", choices=["habitable", "all"], help="initial blob on habitable cells or obstacles too")
    r.add_argument("--sidecar", help="sidecar TOML (default: the PNG's <stem>.toml)")
    r.add_argument("--claim", choices=["scatter", "sort"], default="scatter",
                   help="claim kernel of the parallel engine (identical winners)")
    r.add_argument("--occlusion", type=_int, default=0, metavar="N",
                   help="sensors do not see through walls, each ray sampled at N points (default 0: they "
                        "do, as Jones's; docs/model.md)")
    r.add_argument("--occluders", choices=["all", "edge"], default="all",
                   help="with --occlusion: every impassable px blocks a sensor's view (default), or only "
                        "walls joined to the lattice edge")
    r.add_argument("--engine", choices=["parallel", "sequential"], default="parallel",
                   help="parallel: the JAX model (vmapped seeds); sequential: Jones's one-agent-at-a-time "
                        "update (reference.py, compiled by numba; seeds in parallel processes, no checkpoints)")
    r.add_argument("--start", help="X,Y source cell (for .map arenas)")
    r.add_argument("--goal", help="X,Y source cell (for .map arenas)")
    r.add_argument("--source-radius", type=_int, default=None,
                   help="px radius of the source discs of --start/--goal on a .map (default 3)")
    r.add_argument("--compaction", choices=["on", "off"], default="on",
                   help="re-pack the batch into smaller capacity buckets as the blob shrinks (results do not "
                        "depend on it)")
    r.add_argument("--until", type=_until, choices=UNTIL, default="steps",
                   help="run all --steps (default), or stop once every seed's path has converged "
                        "(plan's rule; --steps is then the budget)")
    r.add_argument("--restart", action="store_true", help="discard the folder's checkpoint and start again")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    q = sub.add_parser("plan", help="plan paths: point queries on a map (or a PNG's sources), one vmapped batch",
                       epilog="example: physarum-jax plan MAP.map --scen MAP.map.scen --sample 16 --min-length 100 "
                              "--out runs/plan")
    q.add_argument("arena", help="Moving AI .map (queries from --start/--goal or --scen) or arena PNG")
    q.add_argument("--start", help="X,Y start cell (.map)")
    q.add_argument("--goal", help="X,Y goal cell (.map)")
    q.add_argument("--scen", help="Moving AI .scen file: one query per row")
    q.add_argument("--sample", type=_int, default=0, help="run K scenario rows chosen at random (default all)")
    q.add_argument("--sample-seed", type=_int, default=0, help="seed of --sample")
    q.add_argument("--min-length", type=float, default=0.0, help="only scenarios with optimum >= this (default 0)")
    q.add_argument("--seeds", type=_int, default=1, help="seeds per query")
    q.add_argument("--seed0", type=_int, default=0, help="first seed")
    q.add_argument("--max-steps", type=_int, default=12000, help="step budget per run")
    q.add_argument("--every", type=_int, default=100, help="snapshot interval")
    q.add_argument("--until", type=_until, choices=UNTIL, default="converged",
                   help="stop when every run's path has converged (default), or run all --max-steps "
                        "(steps; the older word max-steps is accepted)")
    q.add_argument("--source-radius", type=_int, default=3, help="px radius of the query source discs")
    q.add_argument(
        "--scale",
        default=None,
        help="lattice px per map cell: a .map drawn k x k px per cell, or 1/n: n x n cells per "
        "px (lengths still in map cells, the optimum measured on the map), or auto (1/2 where "
        "half the free space lies in open discs 40 cells across, else the least k that makes "
        "corridors 20 px wide, at most 2; docs/planner.md); default: the preset's (planner: auto, paper: 1)",
    )
    q.add_argument("--preset", choices=["planner", "paper"], default="planner",
                   help="planner: grow mode (a small blob at the start grows along the goal's "
                        "chemo-attractant, then adapts), walls as field sinks that sensors do not see "
                        "through, --scale auto; paper: the published shrink model with the appendix's "
                        "values (docs/planner.md)")
    q.add_argument("--mode", choices=["shrink", "grow"], default=None,
                   help="shrink: the paper's blob fills the map and shrinks onto the path; grow: a small "
                        "blob at the start grows along the goal's chemo-attractant gradient, then adapts "
                        "(docs/planner.md); default: the preset's (planner: grow, paper: shrink)")
    q.add_argument("--pick", choices=["shortest"], default=None,
                   help="with --seeds K: also report per query the shortest blob path among the K seeds "
                        "(picks.json, summary's picked)")
    q.add_argument(
        "--islands",
        choices=["wall", "exposure", "auto"],
        default=None,
        help="blocked cells (a .map's) or walls (a PNG's) not joined to the border: wall, exposure obstacles that "
        "repel once uncovered, as in Fig. 7, or auto (exposure on a map drawn at a scale "
        "1/n, else wall); default: the preset's (paper: wall, planner: auto; docs/planner.md)",
    )
    q.add_argument("--occlusion", type=_int, default=None, metavar="N",
                   help="sensors do not see through walls, each ray sampled at N points (0: they do, as "
                        "Jones's); default: the preset's")
    q.add_argument("--occluders", choices=["all", "edge"], default=None,
                   help="with --occlusion: every impassable px blocks a sensor's view, or only walls "
                        "joined to the lattice edge; default: the preset's")
    q.add_argument("--population", type=_int, help="initial agents (unset: density 0.8 of the free cells)")
    q.add_argument("--density", type=float, help="initial agents as a fraction of the free cells")
    q.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a model parameter")
    q.add_argument("--out", required=True, help="output folder")
    q.add_argument("--restart", action="store_true", help="discard the folder's checkpoint and start again")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_plan)

    o = sub.add_parser("optimum", help="octile and Euclidean optima between points",
                       epilog="example: physarum-jax optimum MAP.map --scen MAP.map.scen")
    o.add_argument("arena", help="arena PNG or Moving AI .map")
    o.add_argument("--start", help="X,Y start (a .map cell, or a point on a PNG arena)")
    o.add_argument("--goal", help="X,Y goal")
    o.add_argument("--scen", help="Moving AI .scen file: one query per row")
    o.set_defaults(func=cmd_optimum)

    # The commands below live in modules that import JAX: they are imported only when run,
    # so that --help and bad arguments answer at once.
    r = sub.add_parser("reproduce", help="reproduce a figure of the paper (fig1..fig8, or all)")
    r.add_argument("figure", help="fig1 .. fig8, or all")
    r.add_argument("--seeds", type=_int, default=None, help="seeds per figure (default 16; 2 with --quick)")
    r.add_argument("--out", help="output folder (default results/repro, results/repro-quick with --quick)")
    r.add_argument("--quick", action="store_true", help="fewer seeds, for a quick check of every figure")
    r.add_argument("--smoke", action="store_true", help="100 steps per figure: checks the pipeline only")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_lazy("studies.reproduce", "_cmd"))

    b = sub.add_parser("bench", help="throughput benchmark (agent-steps/s)")
    bench_arguments(b)
    b.set_defaults(func=_lazy("studies.benchmark", "run"))

    w = sub.add_parser("sweep", help="run a parameter sweep from a TOML spec")
    w.add_argument("spec", help="sweep spec (TOML): arena, steps, seeds, [params], [grid] and/or [random]")
    w.add_argument("--out", required=True, help="output folder (an interrupted sweep resumes there)")
    w.add_argument("--chunk", type=_int, help="runs per compiled batch (default: from memory_gb)")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=_lazy("studies.sweep", "_cmd"))

    t = sub.add_parser("study", help="seed-to-seed variability of a sweep's metrics (t and BCa intervals)",
                       epilog="example: physarum-jax study results/sweep_fig1/results.csv --width 0.01")
    t.add_argument("results", help="results.csv of a sweep, or a sweep spec (.toml) to run first")
    t.add_argument("--out", help="output folder (needed when running a spec)")
    t.add_argument("--width", type=float, help="target CI width (default 10 %% of each mean)")
    t.add_argument("--level", type=float, default=0.95, help="confidence level of the intervals")
    t.add_argument("--metric", action="append", help="metric column(s); default all")
    t.set_defaults(func=_lazy("studies.variability", "_cmd"))

    u = sub.add_parser("tune", help="evolution-strategies tuning of parameters (evosax), resumable")
    u.add_argument("spec", help="tuning spec (TOML): arena, steps, strategy, generations, [tune] ranges")
    u.add_argument("--out", required=True, help="output folder")
    u.add_argument("--restart", action="store_true", help="discard the folder's checkpoint and start again")
    u.add_argument("--quiet", action="store_true", help="no progress bar")
    u.set_defaults(func=_lazy("studies.tune", "_cmd"))

    c = sub.add_parser("cache", help="the compiled-program and optimum store: info, or clear it",
                       epilog="the folder is $PHYSARUM_JAX_CACHE (default ~/.cache/physarum-jax/xla); its size cap "
                              "is $PHYSARUM_JAX_CACHE_MAX (default 4G), least recently used entries evicted first")
    c.add_argument(
        "action", choices=["info", "clear"], help="info: folder, entries, size, cap; clear: remove every entry"
    )
    c.set_defaults(func=cmd_cache)
    return p


def cmd_cache(args):
    """``cache info``: the store's folder, entries, size and cap; ``cache clear``: empty it."""
    from ..runs import store
    from ..runs.compile_cache import default_dir
    folder = default_dir()
    if folder is None:
        print(json.dumps({"path": None, "note": "PHYSARUM_JAX_CACHE=off: nothing is stored"}))
        return
    if args.action == "clear":
        gone = store.clear(folder)
        print(f"removed {gone['entries']} entries ({gone['bytes'] / 1e6:.1f} MB) from {folder}")
        return
    print(json.dumps(store.info(folder), indent=1))


def _lazy(module, name):
    """A command function that imports ``physarum_jax.<module>`` when it runs."""
    def run(args):
        import importlib
        return getattr(importlib.import_module(f"physarum_jax.{module}"), name)(args)
    return run


def bench_arguments(ap):
    """The benchmark's options (``physarum-jax bench``)."""
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats, batch 8 only")
    ap.add_argument("--json", help="write results to this file")
    ap.add_argument("--cases", default="a,b,c", help="comma list of a, b, c, gpu, run")
    ap.add_argument("--claims", default="scatter,sort", help="comma list of scatter, sort")


_DISTRIBUTED = ("--coordinator", "--num-processes", "--process-id")


def host_devices(n=None):
    """Split the CPU into ``n`` XLA devices (default: one per core), so that a batch shards over
    them.  Only the CPU platform reads the flag, and only when JAX starts its backend, so call
    this before any computation."""
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={n or os.cpu_count() or 1}").strip()


def _host_devices(argv):
    """``--host-devices N`` (anywhere on the line): split the CPU into N XLA devices so that
    batches shard over them; one run per device fills the cores best (docs/performance.md).
    Must act before JAX starts its backend.  Also lets ``--start -1,0`` be read as a value,
    and takes the several-process options (:func:`_distributed`) from anywhere on the line."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out, i, dist = [], 0, {}
    while i < len(argv):
        tok = argv[i]
        name = tok.split("=", 1)[0]
        if name in _DISTRIBUTED:
            dist[name] = tok.split("=", 1)[1] if "=" in tok else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in tok else 2
            continue
        if tok == "--host-devices" or tok.startswith("--host-devices="):
            n = tok.split("=", 1)[1] if "=" in tok else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in tok else 2
            if not n.isdigit() or int(n) < 1:
                raise InputError("--host-devices", f"expected a positive integer, got {n!r}")
            host_devices(int(n))
            continue
        if tok in ("--start", "--goal") and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        host_devices()   # fast by default: one XLA:CPU device per core (docs/performance.md)
    if dist:
        _distributed(dist)
    return out


def _distributed(opts):
    """Join a jax.distributed job: ``jax.devices()`` then lists every process's devices and
    batches shard over all of them (batch.to_host gives each process the whole result)."""
    missing = [k for k in _DISTRIBUTED if not opts.get(k)]
    if missing:
        raise InputError(missing[0], "several processes need --coordinator, --num-processes and --process-id")
    addr = opts["--coordinator"]
    host, _, port = addr.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError("--coordinator", f"expected HOST:PORT, got {addr!r}")
    n, k = opts["--num-processes"], opts["--process-id"]
    if not n.isdigit() or int(n) < 1:
        raise InputError("--num-processes", f"expected a positive integer, got {n!r}")
    if not k.isdigit() or int(k) >= int(n):
        raise InputError("--process-id", f"expected an integer in 0..{int(n) - 1}, got {k!r}")
    import jax
    jax.config.update("jax_cpu_collectives_implementation", "gloo")   # CPU devices across processes
    jax.distributed.initialize(addr, num_processes=int(n), process_id=int(k))


def _interrupted(console):
    """One line and exit status 130 at any moment.  From the console command, leave at once
    (``os._exit``): tearing the interpreter down under JAX's running threads can crash it, and
    every output is written atomically, so nothing is left half-written."""
    print(INTERRUPTED, file=sys.stderr)
    if console:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    return 130


def main(argv=None):
    console = argv is None   # the console command's Ctrl-C: console.py
    try:
        try:
            argv = _host_devices(argv)
        except InputError as e:
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 2
        try:
            args = build_parser().parse_args(argv)
        except _UsageError as e:
            print(e, file=sys.stderr)
            return 2
        try:
            args.func(args)
        except InputError as e:
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 2
        except FaultError as e:   # the machine, not the input: a full disk, an unwritable file
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 1
    except KeyboardInterrupt:
        return _interrupted(console)
    return 0
