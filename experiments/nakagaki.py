"""Nakagaki's maze (Nature 407, 2000, 470), run with the flow model and grow mode.

    python experiments/nakagaki.py [--seeds 4] [--out docs/results/planner/nakagaki.json]
        [--figure docs/figures/planner/nakagaki.png] [--draw-only]

The arena (``arenas/nakagaki2000.png``) is a schematic drawn after the paper's Fig. 1a, not a
trace of its photograph: the start block, then the two alternatives alpha1 (41 mm) and
alpha2 (33 mm), then the two alternatives beta1 (44 mm) and beta2 (45 mm), then the end block,
with three dead ends; corridors 2 mm wide, 6 px per mm, each alternative's centreline as long
as the paper gives it.  The organism's shortest route is alpha2 + beta1.  Every run's path
is classified by the alternative it passes through in each section (the route cells it
samples most), over seeds and parameter sets of each model; the JSON holds every run and the
tally, the figure one panel per model and parameter set.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from PIL import Image, ImageDraw
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARENA = ROOT / "arenas" / "nakagaki2000.png"
MM = 6          # px per mm
WIDTH = 2 * MM  # corridor width, px
WALL, HAB, SRC = 100, 0, 255

# Centrelines in mm, (x, y) corners; each section's two alternatives join at its two ends.
START, A, B, C, D, END = (4, 30), (10, 30), (43, 30), (49, 30), (79, 30), (85, 30)
ROUTES = {
    "alpha2": [A, B],                                    # 33 mm, straight
    "alpha1": [A, (10, 26), (43, 26), B],                # 4 + 33 + 4 = 41 mm
    "beta1": [C, (49, 37), (79, 37), D],                 # 7 + 30 + 7 = 44 mm
    "beta2": [C, (49, 22.5), (79, 22.5), D],             # 7.5 + 30 + 7.5 = 45 mm
}
LINKS = [[START, A], [B, C], [D, END]]
DEAD_ENDS = [[(26, 30), (26, 40)], [(64, 37), (64, 43)], [(64, 22.5), (64, 16)]]


def centreline_mm(poly):
    return float(sum(np.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(poly[:-1], poly[1:])))


def _corridor(d, poly, value):
    for (x0, y0), (x1, y1) in zip(poly[:-1], poly[1:]):
        lo = (min(x0, x1) * MM - WIDTH / 2, min(y0, y1) * MM - WIDTH / 2)
        hi = (max(x0, x1) * MM + WIDTH / 2 - 1, max(y0, y1) * MM + WIDTH / 2 - 1)
        d.rectangle([lo, hi], fill=value)


def draw():
    """Write the arena PNG and its sidecar; returns each alternative's own cells, (H, W) bool."""
    w, h = 89 * MM, 47 * MM
    im = Image.new("L", (w, h), WALL)
    d = ImageDraw.Draw(im)
    for poly in [*ROUTES.values(), *LINKS, *DEAD_ENDS]:
        _corridor(d, poly, HAB)
    for x, y in (START, END):   # the agar blocks: sources 1 (start) and 2 (end)
        d.ellipse([x * MM - 5, y * MM - 5, x * MM + 5, y * MM + 5], fill=SRC)
    im.save(ARENA)
    ARENA.with_suffix(".toml").write_text(
        "# Nakagaki, Yamada & Toth, Nature 407 (2000) 470, Fig. 1a: a schematic with the paper's route\n"
        "# lengths (experiments/nakagaki.py draws it); source 1 is the start, source 2 the end.\n"
        "[arena]\nobstacle_mode = \"solid\"\ncoverage = \"habitable\"\n"
        f"sources = [[{START[0] * MM}, {START[1] * MM}], [{END[0] * MM}, {END[1] * MM}]]\n")
    masks = {}
    for name, poly in ROUTES.items():
        m = Image.new("L", (w, h), 0)
        _corridor(ImageDraw.Draw(m), poly[1:-1] if len(poly) > 2 else poly, 255)
        masks[name] = np.asarray(m) > 0
    # Each alternative's own cells: off the other's and off the shared junctions.
    for a, b in (("alpha1", "alpha2"), ("beta1", "beta2")):
        ma, mb = masks[a].copy(), masks[b].copy()
        masks[a], masks[b] = ma & ~mb, mb & ~ma
    return masks


def route_of(path, masks):
    """'alpha?+beta?' for a path polyline (x, y) in px: per section, the alternative whose own
    cells it samples most; '?' where it samples neither."""
    pts = np.asarray(path, float)
    seg = [pts[i] + (pts[i + 1] - pts[i]) * t for i in range(len(pts) - 1) for t in np.linspace(0, 1, 20)]
    seg = np.floor(np.asarray(seg)).astype(int)
    hits = {k: int(m[np.clip(seg[:, 1], 0, m.shape[0] - 1), np.clip(seg[:, 0], 0, m.shape[1] - 1)].sum())
            for k, m in masks.items()}
    out = []
    for a, b in (("alpha1", "alpha2"), ("beta1", "beta2")):
        out.append("?" if hits[a] == hits[b] == 0 else (a if hits[a] > hits[b] else b))
    return "+".join(out)


def runs_of(label, rows, masks):
    """One record per plan row: the model and parameter set, the seed, the route kept, its ratio,
    single path and convergence, and the path; printed as the set's routes."""
    out = [{"model": label, "seed": r["seed"], "route": route_of(np.asarray(r["path"]), masks)
            if r["path_found"] else None, "length_ratio": r["length_ratio"], "single_path": r["single_path"],
            "converged_step": r["converged_step"], "path": r["path"]} for r in rows]
    print(label, [o["route"] for o in out], flush=True)
    return out


def run_flow_sets(seeds, masks):
    from physarum_jax.flow.run import run_flow
    from physarum_jax.model.arena import load_arena
    from physarum_jax.planner.plan import Query
    a = load_arena(ARENA)
    pts = np.floor(a.source_points()).astype(int)
    q = [Query(tuple(pts[0].tolist()), tuple(pts[1].tolist()))]
    out = []
    for label, params, static in (("flow, Tero mu = 2", {}, {}), ("flow, Tero mu = 1.5", {"mu": 1.5}, {}),
                                  ("flow, Tero mu = 3", {"mu": 3.0}, {}),
                                  ("flow, Bonifaci", {}, {"rule": "bonifaci"})):
        rows, res = run_flow([a], q, seeds, 400, 5, params=params, static=static, progress=False)
        out += runs_of(label, rows, masks)
    return out


def run_grow_sets(seeds, masks):
    from physarum_jax.model.arena import load_arena
    from physarum_jax.planner.plan import Query, grow_arenas, resolve, run_plans
    out = []
    for label, extra in (("grow, planner preset", {}), ("grow, division_max = 10", {"division_max": 10.0})):
        cfg = resolve("planner", params=extra)
        a = grow_arenas([load_arena(ARENA)])
        pts = np.floor(a[0].source_points()).astype(int)
        q = [Query(tuple(pts[0].tolist()), tuple(pts[1].tolist()))]
        rows, res, _ = run_plans(a, q, seeds, 12000, 100, True, cfg.params, progress=False, static=cfg.static)
        out += runs_of(label, rows, masks)
    return out


def figure(path, runs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    grey = np.asarray(Image.open(ARENA))
    models = list(dict.fromkeys(r["model"] for r in runs))
    fig, axes = plt.subplots(2, (len(models) + 1) // 2, figsize=(4.2 * ((len(models) + 1) // 2), 5.2))
    for ax, m in zip(axes.flat, models):
        ax.imshow(grey, cmap="gray_r", vmin=0, vmax=400)
        rs = [r for r in runs if r["model"] == m]
        for r in rs:
            if r["path"] is not None:
                p = np.asarray(r["path"])
                ax.plot(p[:, 0], p[:, 1], "r-", alpha=0.5, lw=1)
        tally = {}
        for r in rs:
            tally[r["route"]] = tally.get(r["route"], 0) + 1
        ax.set_title(f"{m}\n" + ", ".join(f"{k}: {v}" for k, v in sorted(tally.items(), key=str)), fontsize=8)
        ax.axis("off")
    for ax in list(axes.flat)[len(models):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "planner" / "nakagaki.json"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "planner" / "nakagaki.png"))
    ap.add_argument("--draw-only", action="store_true", help="write the arena and stop")
    args = ap.parse_args(argv)
    masks = draw()
    lengths = {k: centreline_mm(v) for k, v in ROUTES.items()}
    print("centreline mm:", lengths)
    if args.draw_only:
        return
    seeds = list(range(args.seeds))
    runs = run_flow_sets(seeds, masks) + run_grow_sets(seeds, masks)
    tally = {}
    for r in runs:
        tally.setdefault(r["model"], {}).setdefault(str(r["route"]), 0)
        tally[r["model"]][str(r["route"])] += 1
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    from physarum_jax.runs.manifest import environment
    Path(args.out).write_text(json.dumps({"command": " ".join(sys.argv), "environment": environment(),
                                          "centreline_mm": lengths, "tally": tally,
                                          "runs": [{k: v for k, v in r.items() if k != "path"} for r in runs]},
                                         indent=1, default=float))
    figure(args.figure, runs)
    print(json.dumps(tally))


if __name__ == "__main__":
    main()
