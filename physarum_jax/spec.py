"""Type and range checks for the TOML specs (sweep, tune) and sidecars: one clear line per
problem, naming the file and the key, before any work starts."""
from __future__ import annotations

import math

from .errors import InputError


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
