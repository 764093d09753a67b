"""Turning a batch of runs into outputs: per-seed metrics, pictures, montage and GIF."""
from __future__ import annotations

import math

import numpy as np

from ..io import save_image, write_json
from ..runs import viz
from .metrics import ArenaOptimum, network_metrics, path_metrics, series_metrics


def seed_metrics(result, opt: ArenaOptimum, pair=(0, 1), after=0, network=True) -> list[dict]:
    """One dict per seed: seed, final_population, overflow, the path metrics of ``pair``
    (0-based sources) at the last snapshot and at the readout step (keys ``readout_*``), the
    series-derived steps, and, with more than two sources, the network metrics.  Only
    snapshots at steps >= ``after`` are read (e.g. after a source was removed)."""
    arena = opt.arena
    keep = result.t >= after
    rows = []
    for b, seed in enumerate(result.seeds):
        row = {"seed": int(seed), "final_population": int(result.population[b, -1]),
               "overflow": int(np.asarray(result.state.overflow)[b]), "steps": int(result.t[-1])}
        frames, times = result.occ[b][keep], result.t[keep]
        if frames.shape[0] and arena.n_sources >= 2:
            last = path_metrics(frames[-1], opt, pair)
            row.update(last)
            ser = series_metrics(frames, times, opt, pair)
            row.update({k: v for k, v in ser.items() if k not in ("series", "readout_index")})
            ri = ser["readout_index"]
            if ri is None:   # no snapshot holds a thin network: the run reports no path
                ro = {k: (False if isinstance(v, bool) else None) for k, v in last.items()}
                ro["optimal_length"] = last["optimal_length"]
            else:
                ro = last if ri == frames.shape[0] - 1 else path_metrics(frames[ri], opt, pair)
            row.update({f"readout_{k}": v for k, v in ro.items()})
            row["series"] = ser["series"]
            if network and arena.n_sources > 2:
                net = network_metrics(frames[-1], opt)
                row.update({("network_n_loops" if k == "n_loops" else k): v for k, v in net.items()})
        rows.append(json_safe(row))
    return rows


def json_safe(obj):
    """NaN -> None so the JSON is standard."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def panel_indices(times, wanted):
    """Indices of the snapshots nearest each wanted step."""
    times = np.asarray(times)
    return [int(np.argmin(np.abs(times - w))) for w in wanted]


def write_pictures(out, arena, result, seed_index=0, panels=None, scale=None, cols=3, field=False):
    """final.png (every seed's last frame), montage.png (panels of one seed), run.gif."""
    kind = arena.kind
    scale = scale or max(1, 300 // max(kind.shape))
    finals = [viz.label(viz.upscale(viz.frame_rgb(kind, result.occ[b, -1]), scale),
                        f"seed {s} t={int(result.t[-1])}") for b, s in enumerate(result.seeds)]
    save_image(out / "final.png", viz.montage(finals, min(len(finals), 4)))
    times = result.t
    if panels is None:
        panels = np.linspace(0, times[-1], 6).astype(int).tolist()
    idx = panel_indices(times, panels)
    ims = [viz.label(viz.upscale(viz.frame_rgb(kind, result.occ[seed_index, i]), scale), f"t={int(times[i])}")
           for i in idx]
    if field and result.trail.shape[1]:
        ims += [viz.label(viz.upscale(viz.field_rgb(result.trail[seed_index, i]), scale), f"field t={int(times[i])}")
                for i in idx]
    save_image(out / "montage.png", viz.montage(ims, cols))
    frames = [viz.upscale(viz.frame_rgb(kind, f), scale) for f in result.occ[seed_index]]
    viz.save_gif(frames, out / "run.gif")


def write_metrics(out, rows):
    write_json(out / "metrics.json", rows)
