"""Analysis API: the outputs of ``run``, ``sweep`` and ``plan`` as pandas DataFrames.

``load(DIR)``: one row per run (per seed for ``run``, per parameter set x seed for ``sweep``,
per query x seed for ``plan``) with a ``param_id`` (runs with the same parameters share it)
and every resolved model parameter as a column; for a ``tune`` folder, one row per
generation (``generations.csv``).  ``load_series(DIR)``: the per-snapshot series
of a ``run`` folder in long form (seed, param_id, t, metric, value).  The columns are listed
in docs/outputs.md.  pandas is the ``analysis`` extra: the simulator does not need it.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError
from ..model.params import SCALAR_FIELDS


def _pandas():
    try:
        import pandas as pd
    except ImportError:
        raise InputError("physarum_jax.studies.results", "needs pandas: pip install 'physarum-jax[analysis]'") from None
    return pd


def _read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(path, f"cannot read ({e.__class__.__name__}: {e})") from None


def _kind(folder):
    for name, kind in (("plans.json", "plan"), ("results.csv", "sweep"), ("metrics.json", "run"),
                       ("generations.csv", "tune")):
        if (folder / name).exists():
            return kind
    raise InputError(folder, "holds no run, sweep, plan or tune output (metrics.json, results.csv, plans.json "
                             "or generations.csv)")


def load(folder):
    """A DataFrame of the runs in an output folder (see the module doc)."""
    pd = _pandas()
    folder = Path(folder)
    kind = _kind(folder)
    if kind == "tune":   # one row per generation
        return pd.read_csv(folder / "generations.csv")
    man = _read_json(folder / "manifest.json") if (folder / "manifest.json").exists() else {}
    if kind == "sweep":
        df = pd.read_csv(folder / "results.csv")
        swept = [c for c in man.get("swept", []) if c in df.columns]
        base = man.get("resolved_base_params", {})
        for k, v in base.items():
            if k not in df.columns:
                df[k] = v
        df.insert(0, "param_id", df.groupby(swept, sort=True).ngroup() if swept else 0)
        return df
    rows = _read_json(folder / ("plans.json" if kind == "plan" else "metrics.json"))
    df = pd.DataFrame([{k: v for k, v in r.items() if k not in ("series", "path", "source_groups")} for r in rows])
    params = man.get("params", {})
    for k in SCALAR_FIELDS:
        if k in params:
            df[k] = params[k]
    df.insert(0, "param_id", 0)
    return df


def load_series(folder):
    """Per-snapshot series of a ``run`` folder, long form: seed, param_id, t, metric, value
    (float: booleans as 0/1, a missing reading as NaN)."""
    pd = _pandas()
    folder = Path(folder)
    if _kind(folder) != "run":
        raise InputError(folder, "series are kept by run folders only (metrics.json 'series')")
    out = []
    for r in _read_json(folder / "metrics.json"):
        ser = r.get("series") or {}
        t = ser.get("t", [])
        for metric, values in ser.items():
            if metric == "t":
                continue
            out += [{"seed": r["seed"], "param_id": 0, "t": tt, "metric": metric,
                     "value": float("nan") if v is None else float(v)} for tt, v in zip(t, values)]
    return pd.DataFrame(out, columns=["seed", "param_id", "t", "metric", "value"]).astype({"value": float})
