"""Type and range checks for the TOML specs (sweep, tune) and sidecars: one clear line per
problem, naming the file and the key, before any work starts."""
from __future__ import annotations

import math
from pathlib import Path

from .errors import InputError

REQUIRED = object()   # schema default: the key must be given
OPTIONAL = object()   # schema default: the key may be left out, and stays out


def check(path, value, kind, where, lo=None, hi=None):
    """``value`` if it is of ``kind`` within [lo, hi], else an InputError naming ``where``.

    ``kind``: "int" (booleans are not integers here), "float" (an int is taken as a float;
    finite), "str", "table" (a TOML table) or "list"."""
    ok = {"int": isinstance(value, int) and not isinstance(value, bool),
          "float": isinstance(value, (int, float)) and not isinstance(value, bool),
          "str": isinstance(value, str), "table": isinstance(value, dict),
          "list": isinstance(value, list)}[kind]
    names = {"int": "an integer", "float": "a number", "str": "a string", "table": "a table { ... }",
             "list": "a list [ ... ]"}
    if not ok:
        raise InputError(path, f"must be {names[kind]}, got {value!r}", where)
    if kind == "float":
        value = float(value)
        if not math.isfinite(value):
            raise InputError(path, f"must be finite, got {value!r}", where)
    if kind in ("int", "float"):
        if lo is not None and value < lo:
            raise InputError(path, f"must be >= {lo}, got {value!r}", where)
        if hi is not None and value > hi:
            raise InputError(path, f"must be <= {hi}, got {value!r}", where)
    return value


def validate(path, table, schema, where=""):
    """``table`` (a TOML table) checked against ``schema``: {key: (kind, lo, hi, default)}.

    An unknown key, a missing REQUIRED key or a value of the wrong kind or range is one
    InputError naming the file and the key (``where`` prefixes nested keys, e.g. "[arena].").
    ``kind`` None leaves the value to the caller.  Returns a new dict: checked values, and
    defaults for absent keys (OPTIONAL ones stay absent)."""
    for k in table:
        if k not in schema:
            section = f" in {where.rstrip('.')}" if where else ""
            raise InputError(path, f"unknown key {k!r}{section}; allowed: {sorted(schema)}")
    out = {}
    for k, (kind, lo, hi, default) in schema.items():
        if k in table:
            label = f"[{k}]" if kind == "table" and not where else f"{where}{k}"   # top-level tables as [name]
            out[k] = table[k] if kind is None else check(path, table[k], kind, label, lo, hi)
        elif default is REQUIRED:
            raise InputError(path, f"missing {k!r}", where.rstrip(".") or None)
        elif default is not OPTIONAL:
            out[k] = default
    return out


def resolve_file(path, value, key):
    """The file a spec names (relative to the spec's folder), which must exist; as a str."""
    f = (Path(path).parent / value).resolve()
    if not f.exists():
        raise InputError(path, f"{key} {value!r} not found (looked for {f})", key)
    return str(f)
