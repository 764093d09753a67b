"""Reproducibility by seed: seed-to-seed variability of every metric, bootstrap confidence
intervals, and how many seeds a given interval width needs."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import stats

from .errors import InputError


def bootstrap_ci(x, level=0.95, n_boot=2000, seed=0):
    """(mean, lo, hi): percentile bootstrap interval of the mean of finite values of ``x``."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    if x.size == 1:
        return (float(x[0]), math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = rng.choice(x, (n_boot, x.size), replace=True).mean(1)
    a = (1 - level) / 2
    return float(x.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1 - a))


def seeds_needed(x, width, level=0.95):
    """Seeds for a ``level`` normal-approximation interval of the mean no wider than ``width``."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return None
    z = stats.norm.ppf(0.5 + level / 2)
    sd = x.std(ddof=1)
    return max(2, int(math.ceil((2 * z * sd / width) ** 2))) if sd > 0 else 2


def seed_study(cols: dict, group_by=(), metrics=None, width=None, level=0.95) -> list[dict]:
    """One entry per (parameter group, metric): n, mean, sd, CV, bootstrap CI, and seeds needed
    for an interval of ``width`` (default: 10 % of the mean's magnitude)."""
    metrics = metrics or [k for k, v in cols.items() if k != "seed" and k not in group_by and v.dtype.kind == "f"]
    keys = list(zip(*(cols[g] for g in group_by))) if group_by else [()] * len(cols["seed"])
    out = []
    for key in sorted(set(keys)):
        sel = np.array([k == key for k in keys])
        for m in metrics:
            x = cols[m][sel].astype(float)
            fin = x[np.isfinite(x)]
            if fin.size == 0:
                continue
            mean, lo, hi = bootstrap_ci(fin, level)
            sd = float(fin.std(ddof=1)) if fin.size > 1 else math.nan
            w = width if width is not None else 0.1 * abs(mean) or 0.1
            out.append({**dict(zip(group_by, [float(k) for k in key])), "metric": m, "n": int(fin.size),
                        "mean": mean, "sd": sd, "cv": sd / abs(mean) if mean else math.nan,
                        "ci_lo": lo, "ci_hi": hi, "level": level, "width": w,
                        "seeds_needed": seeds_needed(fin, w, level)})
    return out


def register(sub):
    p = sub.add_parser("study", help="seed-to-seed variability of a sweep's metrics (bootstrap CIs)")
    p.add_argument("results", help="results.csv of a sweep, or a sweep spec (.toml) to run first")
    p.add_argument("--out", help="output folder (needed when running a spec)")
    p.add_argument("--width", type=float, help="target CI width (default 10 %% of each mean)")
    p.add_argument("--level", type=float, default=0.95)
    p.add_argument("--metric", action="append", help="metric column(s); default all")
    p.set_defaults(func=_cmd)


def _cmd(args):
    from .io import write_json
    from .report import json_safe
    from .sweep import load_spec, read_results, run_sweep
    path = Path(args.results)
    if path.suffix == ".toml":
        if not args.out:
            raise InputError("--out", "running a sweep spec needs --out DIR")
        spec = load_spec(path)
        res = run_sweep(path, args.out)
        group = sorted(set(spec.get("grid", {})) | set((spec.get("random") or {}).get("ranges", {})))
    else:
        if not path.exists():
            raise InputError(path, "no such file")
        res = path
        group = None
    cols = read_results(res)
    if group is None:
        idx = list(cols).index("seed")
        group = list(cols)[:idx]
    if not 0 < args.level < 1:
        raise InputError("--level", f"must be in (0, 1), got {args.level}")
    for m in args.metric or []:
        if m not in cols:
            raise InputError("--metric", f"no column {m!r} in {res}")
    rows = json_safe(seed_study(cols, tuple(group), args.metric, args.width, args.level))
    out = Path(args.out or Path(res).parent) / "study.json"
    write_json(out, rows)
    for r in rows:
        g = " ".join(f"{k}={r[k]:g}" for k in group)
        print(f"{g:30s} {r['metric']:24s} n={r['n']:3d} mean={r['mean']:.4g} sd={r['sd'] if r['sd'] is not None else float('nan'):.3g} "
              f"CI=[{r['ci_lo'] if r['ci_lo'] is not None else float('nan'):.4g}, {r['ci_hi'] if r['ci_hi'] is not None else float('nan'):.4g}] seeds_needed={r['seeds_needed']}")
    print(f"wrote {out}")
