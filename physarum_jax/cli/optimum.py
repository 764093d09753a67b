"""``physarum-jax optimum``: octile and Euclidean optima between points."""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import InputError


def add_parser(sub):
    o = sub.add_parser("optimum", help="octile and Euclidean optima between points",
                       epilog="example: physarum-jax optimum MAP.map --scen MAP.map.scen")
    o.add_argument("arena", help="arena PNG or Moving AI .map")
    o.add_argument("--start", help="X,Y start (a .map cell, or a point on a PNG arena)")
    o.add_argument("--goal", help="X,Y goal")
    o.add_argument("--scen", help="Moving AI .scen file: one query per row")
    o.set_defaults(func=cmd_optimum)


def cmd_optimum(args):
    from ..stats.geodesic import Geodesic
    from ..stats.octile import octile_length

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
