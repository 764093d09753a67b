"""``physarum-jax plan``: point queries on a map, or a PNG's sources, as one batch."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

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
    until_arg,
    warn_no_removal,
    write_manifest,
)


def add_parser(sub):
    q = sub.add_parser("plan", help="plan paths: point queries on a map (or a PNG's sources), one vmapped batch",
                       epilog="example: physarum-jax plan MAP.map --scen MAP.map.scen --sample 16 --min-length 100 "
                              "--out runs/plan")
    q.add_argument("arena", help="Moving AI .map (queries from --start/--goal or --scen) or arena PNG")
    q.add_argument("--start", help="X,Y start cell (.map)")
    q.add_argument("--goal", help="X,Y goal cell (.map)")
    q.add_argument("--scen", help="Moving AI .scen file: one query per row")
    q.add_argument("--sample", type=int_arg, default=0, help="run K scenario rows chosen at random (default all)")
    q.add_argument("--sample-seed", type=int_arg, default=0, help="seed of --sample")
    q.add_argument("--min-length", type=float, default=0.0, help="only scenarios with optimum >= this (default 0)")
    q.add_argument("--seeds", type=int_arg, default=1, help="seeds per query")
    q.add_argument("--seed0", type=int_arg, default=0, help="first seed")
    q.add_argument("--max-steps", type=int_arg, default=None,
                   help="step budget per run (default 12000; flow mode: 400)")
    q.add_argument("--every", type=int_arg, default=None, help="snapshot interval (default 100; flow mode: 5)")
    q.add_argument("--until", type=until_arg, choices=UNTIL, default="converged",
                   help="stop when every run's path has converged (default), or run all --max-steps "
                        "(steps; the older word max-steps is accepted)")
    q.add_argument("--max-agents", type=int_arg, default=None,
                   help="stop a run whose population passes this many agents (a blob flooding the map; "
                        "its row's capped_step); default: no cap")
    q.add_argument("--source-radius", type=int_arg, default=3, help="px radius of the query source discs")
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
    q.add_argument("--mode", choices=["shrink", "grow", "flow"], default=None,
                   help="shrink: the paper's blob fills the map and shrinks onto the path; grow: a small "
                        "blob at the start grows along the goal's chemo-attractant gradient, then adapts; "
                        "flow: Tero's adaptive tube network on the free cells, not Jones's agents "
                        "(docs/planner.md); default: the preset's (planner: grow, paper: shrink)")
    q.add_argument("--rule", choices=["tero", "bonifaci"], default=None,
                   help="flow mode: the tubes' adaptation, Tero's sigmoid (default) or Bonifaci's linear f(Q) = |Q|")
    q.add_argument("--solver", choices=["direct", "cg"], default=None,
                   help="flow mode: Kirchhoff's law by a sparse LU on the host (default) or by CG in JAX")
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
    q.add_argument("--occlusion", type=int_arg, default=None, metavar="N",
                   help="sensors do not see through walls, each ray sampled at N points (0: they do, as "
                        "Jones's); default: the preset's")
    q.add_argument("--occluders", choices=["all", "edge"], default=None,
                   help="with --occlusion: every impassable px blocks a sensor's view, or only walls "
                        "joined to the lattice edge; default: the preset's")
    q.add_argument("--population", type=int_arg, help="initial agents (unset: density 0.8 of the free cells)")
    q.add_argument("--density", type=float, help="initial agents as a fraction of the free cells")
    q.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a model parameter")
    output_flags(q)
    q.set_defaults(func=cmd_plan)


def _agent_flags_refused(args):
    """Flow mode has no agents: each agent option given is one InputError."""
    for flag, value in (("--population", args.population), ("--density", args.density),
                        ("--max-agents", args.max_agents), ("--occlusion", args.occlusion),
                        ("--occluders", args.occluders)):
        if value is not None:
            raise InputError(flag, "is an option of the agent modes (grow, shrink), not of --mode flow")


def _queries_and_arenas(args, path, scale, islands, kw):
    """(queries, one arena per query) of a .map's --start/--goal or --scen rows, or of a PNG's
    own two sources; ``kw``: population or density (shrink mode)."""
    r = args.source_radius
    if scale != 1 and not str(path).endswith(".map"):
        if args.scale is not None:
            raise InputError("--scale", "is for .map arenas; draw a PNG arena at the size you want")
        scale = 1
    if str(path).endswith(".map"):
        from ..planner.movingai import auto_scale, read_map
        from ..planner.plan import query_arenas, read_queries
        free = read_map(path)
        kw["scale"] = auto_scale(free) if scale == "auto" else scale
        queries = read_queries(args)
        return queries, query_arenas(path, queries, r, free=free, islands=islands, **kw)
    if args.start or args.goal or args.scen:
        raise InputError(path, "a PNG arena's own sources are its query; --start/--goal/--scen are for .map files")
    from ..model.arena import load_arena, wall_islands_as_obstacles
    from ..planner.plan import Query
    a = load_arena(path, **kw)
    if islands == "exposure":   # "auto" on a PNG (drawn at scale 1) keeps walls, as on a .map
        a = wall_islands_as_obstacles(a)
    if a.n_sources < 2:
        raise InputError(path, f"plan needs two sources, the arena has {a.n_sources}")
    pts = np.floor(a.source_points()).astype(int)
    return [Query(tuple(pts[0].tolist()), tuple(pts[1].tolist()))], [a]


def _checked_params(flow, arenas, overrides, static, path):
    """The parameters recorded in the manifest, every query's checked before anything is
    written: the flow model's (and each query's cells on its graph), or the agents' (and grow
    mode's field), with the no-removal warning."""
    if flow:
        from ..flow.graph import build_graph
        from ..flow.network import FLOW_DEFAULTS
        from ..flow.run import query_nodes
        g = build_graph(arenas[0].free_space | (arenas[0].sources > 0))
        for a in arenas:
            query_nodes(g, a)
        return {k: float(overrides.get(k, d[0])) for k, d in FLOW_DEFAULTS.items()}
    from ..model.params import Static, make_params, params_to_dict
    params = [make_params(a, overrides, "--param") for a in arenas]
    warn_no_removal(arenas[0], params[0], static.get("adapt_window", Static.adapt_window),
                    "try a larger --scale" if str(path).endswith(".map") else "draw the arena larger")
    return params_to_dict(params[0])


def cmd_plan(args):
    from ..io import write_json
    check_out(args.out)
    from ..planner.plan import draw_plans, grow_arenas, pick_shortest, resolve, run_plans, summarise, summarise_picks
    from ..stats.report import json_safe

    path = Path(args.arena)
    check_occlusion(args.occlusion)
    cfg = resolve(args.preset, args.mode, args.scale, args.islands, param_pairs(args.param),
                  rule=args.rule, solver=args.solver, occlusion_samples=args.occlusion, occluders=args.occluders)
    mode, islands, static = cfg.mode, cfg.islands, cfg.static
    flow = mode == "flow"
    max_steps = args.max_steps or (400 if flow else 12000)
    every = args.every or (5 if flow else 100)
    check_counts(("--seeds", args.seeds, 1), ("--max-steps", max_steps, 1), ("--every", every, 1),
                 ("--sample", args.sample or 1, 1), ("--max-agents", args.max_agents or 1, 1))
    check_seeds(args.seeds)
    if max_steps % every:
        raise InputError("--every", f"{every} does not divide --max-steps {max_steps}")
    check_source_radius(args.source_radius)
    kw = {k: v for k, v in (("population", args.population), ("density", args.density)) if v is not None}
    if flow:
        _agent_flags_refused(args)
    if mode == "grow" and kw:
        raise InputError("--population" if "population" in kw else "--density",
                         "grow mode's initial blob fills the start disc; --population/--density are for shrink mode")
    queries, arenas = _queries_and_arenas(args, path, cfg.scale, islands, kw)
    if mode == "grow":
        arenas = grow_arenas(arenas)
    params_record = _checked_params(flow, arenas, cfg.params, static, path)
    out = Path(args.out)
    seeds = list(range(args.seed0, args.seed0 + args.seeds))
    with OutputLock(out):
        restart(out, args)
        if flow:
            from ..flow.run import draw_flow, run_flow
            rows, res = run_flow(arenas, queries, seeds, max_steps, every, args.until == "converged", cfg.params,
                                 progress=not args.quiet, checkpoint_dir=out / "checkpoint", static=static)
        else:
            rows, res, _ = run_plans(arenas, queries, seeds, max_steps, every, args.until == "converged",
                                     cfg.params, progress=not args.quiet, checkpoint_dir=out / "checkpoint",
                                     static=static, max_agents=args.max_agents)
        summary = summarise(rows)
        if args.pick == "shortest":
            picks = pick_shortest(rows)
            summary["picked"] = summarise_picks(picks)
            write_json(out / "picks.json", json_safe(picks))
        write_json(out / "plans.json", json_safe(rows))
        write_json(out / "summary.json", json_safe(summary))
        (draw_flow if flow else draw_plans)(out / "plans.png", arenas, rows, res)
        write_manifest(out, [path, args.scen], params_record, seeds,
                       max_steps, queries=[[list(q.start), list(q.goal)] for q in queries],
                       until=args.until, source_radius=args.source_radius, preset=args.preset, mode=mode,
                       pick=args.pick, scale=kw.get("scale", 1), islands=islands, max_agents=args.max_agents,
                       every=every, **static)
    print(json.dumps({k: v for k, v in json_safe(summary).items() if k != "buckets"}))
    print(f"wrote {out}/plans.json, {'picks.json, ' if args.pick else ''}summary.json, plans.png")
