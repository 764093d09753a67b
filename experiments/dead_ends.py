"""How fast a dead-end pseudopod withdraws: the tip of a band in a dead-end corridor, over time.

    python experiments/dead_ends.py [--width 32] [--length 130] [--steps 8000] [--every 250]
        [--seeds 3] [--preset planner] [--param KEY=VALUE ...] [--out FILE.json] [--pictures FILE.png]

The arena is a T: a corridor ``width`` px wide between two source discs at its ends, and
from its middle a dead-end branch of the same width, ``length`` px long, ending at a wall.
The blob fills both; the band between the sources stays, and the paper says the branch's
pseudopodium withdraws ("withdrawal of pseudopodia, for example from dead-ends").  Per
snapshot this records the agents in the branch and the depth of its tip (the deepest row of
the branch holding at least TIP_AGENTS agents), and whether the blob still holds its path
(metrics.frame_summary).  The withdrawal speed is the slope of a straight-line fit to the
tip depth while the tip is between 10 % and 90 % of the branch; the branch is empty at the
first snapshot with no tip.  A maze's blob keeps every dead end of its corridors until the
tips have walked back to the route, so its pruning time is about the longest dead-end
branch over this speed.

    python experiments/dead_ends.py --reach NAME:K:SEED [--scale 1] [--out FILE.json]

does that sum for K scenarios of a Moving AI map (sampled as experiments/planner.py does):
per query, the dead-end reach, the octile distance (lattice px) from the query's optimal
route (every cell on some octile shortest path) to the free cell furthest from it in the
query's component, and the steps a tip withdrawing at ``--speed`` px/step takes to cover it.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import time

import numpy as np

TIP_AGENTS = 3    # a branch row with fewer agents than this is past the tip
MARGIN = 8        # wall px round the arena


def tee(width, length):
    """(kind codes, branch box (y0, y1, x0, x1)) of the T arena."""
    from physarum_jax.model.arena import HABITABLE, SOURCE, WALL
    h, w = 2 * MARGIN + width + length + 4, max(10 * width, 8 * length // 3)
    k = np.full((h, w), WALL, np.uint8)
    top = MARGIN + 4
    k[top:top + width, MARGIN:w - MARGIN] = HABITABLE
    x0 = w // 2 - width // 2
    k[top + width:top + width + length, x0:x0 + width] = HABITABLE
    yy, xx = np.mgrid[:h, :w]
    for cx in (MARGIN + 6, w - MARGIN - 7):
        k[(yy - (top + width // 2)) ** 2 + (xx - cx) ** 2 <= 9] = SOURCE
    return k, (top + width, top + width + length, x0, x0 + width)


def tip_depths(occ, box):
    """(seeds, snapshots) depth in px of the branch's tip below the corridor (0: no tip)."""
    y0, y1, x0, x1 = box
    rows = occ[:, :, y0:y1, x0:x1].sum(3) >= TIP_AGENTS            # (S, n, length)
    deepest = rows.shape[2] - np.argmax(rows[:, :, ::-1], axis=2)   # 1-based deepest full row
    return np.where(rows.any(2), deepest, 0)


def speed(t, depth, length):
    """px/step the tip withdraws (a line fitted while 0.1 L < depth < 0.9 L); None if too few points."""
    sel = (depth > 0.1 * length) & (depth < 0.9 * length)
    if sel.sum() < 3:
        return None
    return float(-np.polyfit(t[sel], depth[sel], 1)[0])


def reach_table(spec, scale, speed_px):
    from physarum_jax.planner.movingai import read_map
    from physarum_jax.stats.octile import route_reach
    from planner import sample_queries  # the sibling script (run as python experiments/...)
    name, k, seed = spec.split(":")
    path, queries = sample_queries(name, int(k), int(seed))
    free = read_map(path)
    out = []
    for i, q in enumerate(queries):
        r = route_reach(free, q.start, q.goal) * scale
        out.append({"query": i, "start": list(q.start), "goal": list(q.goal), "octile_optimum": q.octile_optimum,
                    "reach_px": r, "steps_to_withdraw": r / speed_px})
        print(json.dumps(out[-1]), flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=32)
    ap.add_argument("--length", type=int, default=130)
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--every", type=int, default=250)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--preset", choices=["paper", "planner"], default="planner")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out")
    ap.add_argument("--pictures", metavar="FILE.png", help="montage of seed 0 at 8 snapshots")
    ap.add_argument("--reach", metavar="NAME:K:SEED", help="dead-end reach of K scenarios of a Moving AI map")
    ap.add_argument("--scale", type=int, default=1, help="with --reach: lattice px per map cell")
    ap.add_argument("--speed", type=float, default=None, help="with --reach: tip speed, px/step")
    args = ap.parse_args(argv)
    if not (9 <= args.width <= 128 and 20 <= args.length <= 1024):
        ap.error("--width must be in 9..128 px and --length in 20..1024 px")
    if args.steps < args.every or args.steps % args.every or args.seeds < 1:
        ap.error("--steps must be a positive multiple of --every, and --seeds at least 1")
    if args.reach:
        parts = args.reach.split(":")
        if len(parts) != 3 or not (parts[1].isdigit() and parts[2].isdigit()):
            ap.error(f"--reach expects NAME:K:SEED, got {args.reach!r}")
        if args.speed is not None and not args.speed > 0:
            ap.error("--speed must be positive")
        if args.speed is None:
            ap.error("--reach needs --speed (px/step, as measured by this script's T arena)")
        rows = reach_table(args.reach, args.scale, args.speed)
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps({"command": vars(args), "queries": rows}, indent=1))
        return rows

    from physarum_jax.model.arena import arena_from_masks
    from physarum_jax.model.step import Model
    from physarum_jax.planner.plan import PRESETS, preset_params, preset_static
    from physarum_jax.runs.batch import run_batch
    from physarum_jax.stats.metrics import ArenaOptimum, frame_summary
    preset = PRESETS[args.preset]
    params = {**preset_params(preset, "shrink"),   # a dead end of the shrinking blob
              **{k: float(v) for k, v in (p.split("=", 1) for p in args.param)}}
    kind, box = tee(args.width, args.length)
    arena = arena_from_masks(kind, f"tee:{args.width}x{args.length}", obstacle_mode="solid")
    model = Model.build(arena, **preset_static(preset))
    t0 = time.perf_counter()
    res = run_batch(model, model.params(params), list(range(args.seeds)), args.steps, args.every,
                    chunk_steps=max(args.every, 1000))
    wall = time.perf_counter() - t0
    y0, y1, x0, x1 = box
    branch = res.occ[:, :, y0:y1, x0:x1].sum((2, 3))
    depth = tip_depths(res.occ, box)
    opt = ArenaOptimum(arena)
    found = np.array([[frame_summary(res.occ[s, i], opt)["path_found"] for i in range(len(res.t))]
                      for s in range(args.seeds)])
    runs = []
    for s in range(args.seeds):
        empty = np.nonzero((depth[s] == 0) & (res.t > 0))[0]
        runs.append({"seed": s, "speed_px_per_step": speed(res.t, depth[s], args.length),
                     "empty_step": int(res.t[empty[0]]) if empty.size else None,
                     "path_found_end": bool(found[s, -1]), "population_end": int(res.population[s, -1]),
                     "branch_agents": branch[s].astype(int).tolist(), "tip_depth": depth[s].astype(int).tolist()})
    if args.pictures:
        from physarum_jax.io import save_image
        from physarum_jax.runs.viz import frame_rgb, label, montage
        idx = np.linspace(0, len(res.t) - 1, 8).round().astype(int)
        save_image(args.pictures, montage([label(frame_rgb(kind, res.occ[0, i]),
                                                 f"t={int(res.t[i])} tip {int(depth[0, i])} px") for i in idx], 4))
    sp = [r["speed_px_per_step"] for r in runs if r["speed_px_per_step"] is not None]
    out = {"command": vars(args), "t": res.t.astype(int).tolist(), "wall_s": wall,
           "population_start": int(res.population[0, 0]),
           "median_speed_px_per_step": float(np.median(sp)) if sp else None,
           "emptied": sum(r["empty_step"] is not None for r in runs),
           "path_found_end": sum(r["path_found_end"] for r in runs), "runs": runs}
    print(json.dumps({k: v for k, v in out.items() if k != "runs"} |
                     {"empty_steps": [r["empty_step"] for r in runs],
                      "speeds": [None if v is None else round(v, 4) for v in (r["speed_px_per_step"] for r in runs)]}))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    import sys

    from physarum_jax.errors import InputError
    try:
        main()
    except InputError as e:   # bad map or scenario file: one line, as the CLI does
        print(f"dead_ends.py: error: {e}", file=sys.stderr)
        sys.exit(2)
