"""Reproduce the seed paper's experiments (Figs. 1-8) as numbers over many seeds.

    physarum-jax reproduce fig1 [--seeds 16] [--out results/repro] [--quick]
    physarum-jax reproduce all --quick          # every figure, fewer seeds

Each figure runs its seeds as one vmapped batch and writes, under OUT/figN/: montage.png
(panels at the figure's time points, labelled t=...), run.gif, metrics.json (one object per
seed) and summary.json (the figure's outcome measures over seeds).
"""
from __future__ import annotations

import dataclasses
from importlib.resources import files
import json
import math
from pathlib import Path
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from ..io import make_folder, write_json
from ..model.arena import load_arena
from ..model.rng import MAX_SEEDS
from ..model.step import Model
from ..runs.batch import run_batch
from ..stats.metrics import ArenaOptimum, path_metrics
from ..stats.report import json_safe, seed_metrics, write_pictures


def arena_path(name):
    """The packaged figure arena ``name`` (``arenas/NAME.png`` with its sidecar), as a path;
    an installed wheel carries them as package data (``physarum_jax.arenas``)."""
    try:
        base = files("physarum_jax.arenas")
    except ModuleNotFoundError:   # a source tree (editable install): the top-level arenas/
        base = Path(__file__).resolve().parents[2] / "arenas"
    return Path(str(base / f"{name}.png"))


@dataclasses.dataclass(frozen=True)
class Figure:
    arena: str
    steps: int
    every: int
    panels: tuple            # the paper's time points
    cols: int
    pair: tuple = (0, 1)     # 0-based sources whose path is measured
    network: bool = False    # also measure the multi-source network (Fig. 2)
    phases: tuple = ()       # (label, step) points at which to measure (Fig. 5)
    baseline: bool = False   # also run with solid obstacles on the same arena (Figs. 7/8)
    field: bool = False      # render the gradient field (Fig. 8)
    wall_depth: int = 1      # repellent sites: wall px within this many px of the arena
    after: int = 0           # outcomes measured on snapshots after this step (Figs. 3/4)
    arms: tuple = ()         # (label, wall factor after each sidecar event): arms run side by side (Fig. 5)


FIGURES = {
    "fig1": Figure("fig1", 5000, 50, (1, 1, 142, 304, 1534, 4709), 3),
    "fig2": Figure("fig2", 4500, 50, (1, 150, 411, 4292), 4, network=True),
    "fig3": Figure("fig3", 8000, 100, (4000, 4500, 5500, 8000), 4, pair=(0, 3), after=4000),
    "fig4": Figure("fig4", 8000, 100, (4000, 4500, 5500, 8000), 4, pair=(0, 2), after=4000),
    # Fig. 5 runs the paper's sequence (off, on at 5000, x2 at 7500) beside two controls on
    # the same seeds (repellent never on; on at 5000 but never stronger), so that the
    # repellent's effect is not confounded with the blob's own continued shrinking.
    "fig5": Figure("fig5", 10000, 100, (1, 1, 146, 506, 2546, 4579, 5946, 9376), 4,
                   phases=(("off", 5000), ("on", 7500), ("stronger", 10000)),
                   arms=(("stronger", (1.0, 2.0)), ("on", (1.0, 1.0)), ("off", (0.0, 0.0)))),
    "fig6": Figure("fig6", 5500, 50, (1, 128, 239, 368, 2199, 5032), 3),
    "fig7": Figure("fig7", 17000, 100, (1, 90, 1560, 4350, 5730, 7050, 8240, 17000), 4, baseline=True),
    "fig8": Figure("fig8", 17000, 100, (1, 2000, 5000, 9000, 13000, 17000), 3, baseline=True, field=True),
}


def _frac(xs):
    xs = [bool(x) for x in xs]
    return sum(xs) / len(xs) if xs else None


def _median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.median(xs)) if xs else None


def _slice(res, lo, hi):
    """Runs lo..hi of a batch result (for figures that run several arms side by side)."""
    state = jax.tree_util.tree_map(lambda x, ax: x[lo:hi] if ax == 0 else x, res.state, res.state_axes,
                                   is_leaf=lambda x: x is None)
    return dataclasses.replace(res, seeds=res.seeds[lo:hi], state=state, population=res.population[lo:hi],
                               moved=res.moved[lo:hi], occ=res.occ[lo:hi], trail=res.trail[lo:hi])


def outcome(rows, prefix=""):
    g = lambda k: [r.get(prefix + k) for r in rows]   # noqa: E731
    return {"seeds": len(rows), "path_found_fraction": _frac(g("path_found")),
            "single_path_fraction": _frac(g("single_path")),
            "no_loop_path_fraction": _frac([f and n == 0 for f, n in zip(g("path_found"), g("n_loops"))]),
            "median_length_ratio": _median(g("length_ratio")),
            "median_n_loops": _median(g("n_loops")),
            "loops_fraction": _frac([n is not None and n >= 1 for n in g("n_loops")]),
            "median_clearance_mean": _median(g("clearance_mean")),
            "median_clearance_min": _median(g("clearance_min"))}


def smoke_version(fig, steps=100, every=50):
    """The same figure at a tiny step budget (the test suite's smoke run)."""
    scale = steps / fig.steps
    return dataclasses.replace(
        fig,
        steps=steps,
        every=every,
        after=0,
        panels=tuple(int(p * scale) for p in fig.panels),
        phases=tuple((lab, max(every, int(st * scale) // every * every)) for lab, st in fig.phases),
    )


def run_figure(name, seeds=16, out="results/repro", progress=True, smoke=False):
    fig = smoke_version(FIGURES[name]) if smoke else FIGURES[name]
    out = Path(out) / name
    make_folder(out)
    t0 = time.perf_counter()
    arena = load_arena(arena_path(fig.arena))
    model = Model.build(arena, wall_depth=fig.wall_depth)
    seed_list = list(range(seeds))
    base = model.params()
    arms = fig.arms or (("main", None),)
    plist, run_seeds = [], []
    for _, factors in arms:
        wall = None if factors is None else jnp.asarray(factors, jnp.float32)
        p = (
            base
            if wall is None
            else dataclasses.replace(base, events=dataclasses.replace(base.events, wall_factor=wall))
        )
        plist += [p] * len(seed_list)
        run_seeds += seed_list
    full = run_batch(model, plist, run_seeds, fig.steps, fig.every, chunk_steps=1000, field_frames=fig.field,
                     progress=progress, checkpoint_dir=out / "checkpoint", desc=name)
    n = len(seed_list)
    res = _slice(full, 0, n)          # the first arm is the paper's sequence
    opt = ArenaOptimum(arena)
    rows = seed_metrics(res, opt, fig.pair, fig.after)
    summary = {
        "figure": name,
        "arena": f"arenas/{fig.arena}.png",
        "steps": fig.steps,
        "pair": [p + 1 for p in fig.pair],
        "final": outcome(rows),
        "readout": outcome(rows, "readout_"),
        "median_readout_step": _median([r["readout_step"] for r in rows]),
        "median_converged_step": _median([r["converged_step"] for r in rows]),
    }
    if fig.network:
        summary["all_connected_fraction"] = _frac([r["sources_connected"] for r in rows])
        summary["median_network_ratio"] = _median([r["network_ratio"] for r in rows])
        summary["mst_length"] = rows[0]["mst_length"]
    if fig.phases:
        summary["phases"] = {}
        for label, step in fig.phases:
            i = int(np.argmin(np.abs(res.t - step)))
            ph = [path_metrics(res.occ[b, i], opt, fig.pair) for b in range(len(seed_list))]
            for r, p in zip(rows, ph):
                r[f"phase_{label}"] = p
            summary["phases"][label] = {"step": int(res.t[i]), **outcome(ph)}
        cl = [summary["phases"][lab]["median_clearance_mean"] for lab, _ in fig.phases]
        summary["phase_clearance_rises_strictly"] = bool(
            all(c is not None for c in cl) and all(a < b for a, b in zip(cl, cl[1:]))
        )
    if fig.arms:
        summary["arms"], by_label = {}, {}
        for k, (label, factors) in enumerate(arms):
            by_label[label] = rows if k == 0 else seed_metrics(_slice(full, k * n, (k + 1) * n), opt, fig.pair)
            summary["arms"][label] = {"wall_factors": list(factors), **outcome(by_label[label])}
            if k:
                write_json(out / f"metrics_{label}.json", by_label[label])
        order = ("off", "on", "stronger")
        cl = [summary["arms"][lab]["median_clearance_mean"] for lab in order]
        summary["clearance_rises_strictly"] = bool(all(c is not None for c in cl) and cl[0] < cl[1] < cl[2])
        per_seed = zip(*([r["clearance_mean"] for r in by_label[lab]] for lab in order))
        summary["seeds_clearance_rising"] = _frac([None not in c and c[0] < c[1] < c[2] for c in per_seed])
    if fig.baseline:
        solid = load_arena(arena_path(fig.arena), obstacle_mode="solid", coverage="habitable")
        sm = Model.build(solid)
        bres = run_batch(sm, sm.params(), seed_list, fig.steps, fig.every, chunk_steps=1000, progress=progress,
                         checkpoint_dir=out / "checkpoint_solid", desc=f"{name} solid")
        brows = seed_metrics(bres, ArenaOptimum(solid), fig.pair)
        summary["solid_baseline"] = {"final": outcome(brows), "readout": outcome(brows, "readout_")}
        write_json(out / "metrics_solid.json", brows)
    write_pictures(out, arena, res, panels=list(fig.panels), cols=fig.cols, field=fig.field)
    write_json(out / "metrics.json", rows)
    summary["wall_s"] = time.perf_counter() - t0
    write_json(out / "summary.json", json_safe(summary))
    return summary




def _cmd(args):
    seeds = args.seeds if args.seeds is not None else (2 if args.quick else 16)
    if not 1 <= seeds <= MAX_SEEDS:
        raise InputError("--seeds", f"must be in 1..{MAX_SEEDS}, got {seeds}")
    if args.figure != "all" and args.figure not in FIGURES:
        raise InputError("figure", f"unknown figure {args.figure!r}; choose from {', '.join(sorted(FIGURES))}, all")
    names = sorted(FIGURES) if args.figure == "all" else [args.figure]
    out = args.out or (
        "results/repro-quick" if args.quick else ("results/repro-smoke" if args.smoke else "results/repro")
    )
    t0 = time.perf_counter()
    for n in names:
        s = run_figure(n, seeds, out, progress=not args.quiet, smoke=args.smoke)
        print(json.dumps({"figure": n, "final": s["final"], "wall_s": round(s["wall_s"], 1)}))
    print(f"{len(names)} figure(s), {seeds} seed(s) each, in {time.perf_counter() - t0:.0f} s; outputs in {out}/")
