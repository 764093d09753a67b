"""Reproducibility by seed: seed-to-seed variability of every metric, bootstrap confidence
intervals, and how many seeds a given interval width needs."""
from __future__ import annotations

import math
from pathlib import Path
import sys

import numpy as np
from scipy import stats

from ..errors import InputError
from ..io import write_json
from ..stats.report import json_safe
from .sweep import load_spec, read_results, run_sweep

FEW_SEEDS = 5   # below this, intervals are shown with a warning: they say little


def t_interval(x, level=0.95):
    """(mean, lo, hi): Student-t interval of the mean of the finite values of ``x``."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    if x.size == 1:
        return (float(x[0]), math.nan, math.nan)
    m, se = float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))
    h = stats.t.ppf(0.5 + level / 2, x.size - 1) * se
    return m, m - h, m + h


def bootstrap_ci(x, level=0.95, n_boot=2000, seed=0):
    """(mean, lo, hi): BCa bootstrap interval of the mean (``scipy.stats.bootstrap``), beside
    the t-interval; NaN bounds where it is undefined (fewer than 3 values, or all equal)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    if x.size < 3 or np.all(x == x[0]):
        return (float(x.mean()), math.nan, math.nan)
    r = stats.bootstrap((x,), np.mean, confidence_level=level, n_resamples=n_boot, method="BCa",
                        random_state=np.random.default_rng(seed))
    return float(x.mean()), float(r.confidence_interval.low), float(r.confidence_interval.high)


def seeds_needed(x, width, level=0.95, max_n=100000):
    """Seeds n for a ``level`` t-interval of the mean no wider than ``width``, with the sd
    estimated from ``x``: the least n with 2 t(n-1) sd / sqrt(n) <= width."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return None
    sd = x.std(ddof=1)
    if sd == 0:
        return 2
    for n in range(2, max_n + 1):
        if 2 * stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n) <= width:
            return n
    return None


def seed_study(cols: dict, group_by=(), metrics=None, width=None, level=0.95) -> list[dict]:
    """One entry per (parameter group, metric): n, mean, sd, CV, the t-interval (``ci_lo``,
    ``ci_hi``), the BCa bootstrap interval beside it (``bca_lo``, ``bca_hi``), and the seeds a
    t-interval of ``width`` needs (default width: 10 % of the mean's magnitude)."""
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
            mean, lo, hi = t_interval(fin, level)
            _, blo, bhi = bootstrap_ci(fin, level)
            sd = float(fin.std(ddof=1)) if fin.size > 1 else math.nan
            w = width if width is not None else 0.1 * abs(mean) or 0.1
            out.append({**dict(zip(group_by, [float(k) for k in key])), "metric": m, "n": int(fin.size),
                        "mean": mean, "sd": sd, "cv": sd / abs(mean) if mean else math.nan,
                        "ci_lo": lo, "ci_hi": hi, "bca_lo": blo, "bca_hi": bhi, "level": level, "width": w,
                        "seeds_needed": seeds_needed(fin, w, level)})
    return out




def _cmd(args):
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
    if "seed" not in cols or not len(cols["seed"]):
        raise InputError(res, "not a sweep's results table: no 'seed' column or no rows")
    if group is None:
        idx = list(cols).index("seed")
        group = list(cols)[:idx]
    if not 0 < args.level < 1:
        raise InputError("--level", f"must be in (0, 1), got {args.level}")
    for m in args.metric or []:
        if m not in cols:
            raise InputError("--metric", f"no column {m!r} in {res}")
    if args.width is not None and not (math.isfinite(args.width) and args.width > 0):
        raise InputError("--width", f"must be a positive number, got {args.width}")
    rows = json_safe(seed_study(cols, tuple(group), args.metric, args.width, args.level))
    few = sorted({r["n"] for r in rows if r["n"] < FEW_SEEDS})
    if few:
        print(f"physarum-jax: warning: some groups have only {', '.join(map(str, few))} seed(s); "
              f"intervals from fewer than {FEW_SEEDS} seeds say little", file=sys.stderr)
    out = Path(args.out or Path(res).parent) / "study.json"
    write_json(out, rows)
    for r in rows:
        g = " ".join(f"{k}={r[k]:g}" for k in group)
        print(
            f"{g:30s} {r['metric']:24s} n={r['n']:3d} mean={r['mean']:.4g} sd={_num(r['sd']):.3g} "
            f"CI=[{_num(r['ci_lo']):.4g}, {_num(r['ci_hi']):.4g}] seeds_needed={r['seeds_needed']}"
        )
    print(f"wrote {out}")


def _num(v):
    """A printed statistic: NaN where there is none."""
    return float("nan") if v is None else v
