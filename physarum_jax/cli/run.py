"""``physarum-jax run``: K seeds of one arena as one vmapped batch."""
from __future__ import annotations

import json
import os
from pathlib import Path

from ..errors import InputError
from ..io import OutputLock, check_out
from .common import (
    UNTIL,
    check_counts,
    check_occlusion,
    check_seeds,
    check_source_radius,
    int_arg,
    output_flags,
    param_pairs,
    restart,
    timing,
    until_arg,
    warn_late_events,
    warn_no_removal,
    write_manifest,
)


def add_parser(sub):
    r = sub.add_parser("run", help="run K seeds of one arena as a vmapped batch",
                       epilog="example: physarum-jax run arenas/fig1.png --steps 5000 --seeds 4 --out runs/fig1")
    r.add_argument("arena", help="arena PNG (with optional <stem>.toml sidecar) or Moving AI .map")
    r.add_argument("--steps", type=int_arg, default=5000, help="steps per run")
    r.add_argument("--seeds", type=int_arg, default=4, help="number of seeds (run as one batch)")
    r.add_argument("--seed0", type=int_arg, default=0, help="first seed")
    r.add_argument("--every", type=int_arg, default=0, help="snapshot interval (default steps/50)")
    r.add_argument("--chunk", type=int_arg, default=1000, help="steps per compiled chunk (progress, checkpoints)")
    r.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a model parameter")
    r.add_argument("--population", type=int_arg, help="initial agents (overrides the sidecar)")
    r.add_argument("--density", type=float, help="initial agents as a fraction of the coverable cells")
    r.add_argument(
        "--obstacle-mode", choices=["exposure", "solid"], help="obstacles repel once uncovered, or are walls"
    )
    r.add_argument("--coverage", choices=["habitable", "all"], help="initial blob on habitable cells or obstacles too")
    r.add_argument("--sidecar", help="sidecar TOML (default: the PNG's <stem>.toml)")
    r.add_argument("--claim", choices=["scatter", "sort"], default="scatter",
                   help="claim kernel of the parallel engine (identical winners)")
    r.add_argument("--occlusion", type=int_arg, default=0, metavar="N",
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
    r.add_argument("--source-radius", type=int_arg, default=None,
                   help="px radius of the source discs of --start/--goal on a .map (default 3)")
    r.add_argument("--compaction", choices=["on", "off"], default="on",
                   help="re-pack the batch into smaller capacity buckets as the blob shrinks (results do not "
                        "depend on it)")
    r.add_argument("--until", type=until_arg, choices=UNTIL, default="steps",
                   help="run all --steps (default), or stop once every seed's path has converged "
                        "(plan's rule; --steps is then the budget)")
    output_flags(r)
    r.set_defaults(func=cmd_run)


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
        check_source_radius(r)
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
    check_counts(("--steps", args.steps, 1), ("--seeds", args.seeds, 1), ("--chunk", args.chunk, 1))
    check_seeds(args.seeds, "use a sweep spec's seed list")
    if args.every < 0:
        raise InputError("--every", f"must be >= 0 (0: steps/50), got {args.every}")
    if not 0 <= args.seed0 <= 2**31 - 1 - args.seeds:
        raise InputError("--seed0", f"seeds must lie in 0..2**31-1, got first seed {args.seed0}")
    arena = load_any_arena(args.arena, args)
    warn_late_events(arena, args.steps)
    if args.until == "converged" and (arena.n_sources < 2 or args.engine == "sequential"):
        raise InputError("--until", "converged needs two sources and the parallel engine")
    every = args.every or max(1, args.steps // 50)
    if args.steps % every:
        raise InputError("--every", f"{every} does not divide --steps {args.steps}")
    check_occlusion(args.occlusion)
    if args.occlusion and args.engine == "sequential":
        raise InputError("--occlusion", "the sequential engine is Jones's update, whose sensors see through walls")
    model = Model.build(arena, claim=args.claim, occlusion_samples=args.occlusion, occluders=args.occluders)
    overrides = param_pairs(args.param)
    params = model.params(overrides, "--param")
    warn_no_removal(arena, params, model.static.adapt_window, "draw the arena larger")
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    if args.engine == "sequential" and float(params.adapt_free_share) != 0:
        raise InputError("--param", "adapt_free_share: the sequential engine is Jones's update, with his division "
                                    "and removal ranges")
    if args.engine == "sequential":
        from ..runs.reference import has_compiler, run_sequential
        if not has_compiler():
            raise InputError("--engine", "the sequential engine needs numba: pip install -e '.[reference]'")
    out = Path(args.out)
    from ..stats.metrics import ArenaOptimum
    opt = ArenaOptimum(arena).prepare()   # before the compiler runs: the two never share memory
    with OutputLock(out):
        restart(out, args)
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
        write_manifest(out, arena_inputs(arena), params_to_dict(params), seeds, args.steps,
                        engine=args.engine, static=repr(model.static), timing=timing(res))
    brief = [{k: r.get(k) for k in ("seed", "final_population", "path_found", "length_ratio", "n_loops")}
             for r in rows]
    print(json.dumps(brief))
    if timing(res):
        print("compile {compile_s:.1f} s, run {run_s:.1f} s".format(**{"compile_s": 0.0, "run_s": 0.0, **timing(res)}))
    print(f"wrote {out}/metrics.json, final.png, montage.png, run.gif")
