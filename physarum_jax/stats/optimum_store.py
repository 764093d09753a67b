"""The arenas' geodesic optima kept per machine: the any-angle optimum of a 200x260 arena
takes about 3 s to build (geodesic.py's visibility graph; a 512 x 512 map's, 12 s), and it
depends only on the free space and the two points.

Entries live in ``optima/`` in the compilation cache's folder (compile_cache.py; ``off``
turns them off with it), keyed by the package source, the free-space mask, the move radius
and the points.  Each carries its key and checksum (``store.seal``): a damaged or
mismatched entry is computed afresh and replaced, never trusted.
"""
from __future__ import annotations

import hashlib
import io
import math
from pathlib import Path

import numpy as np

from ..digest import array_sha256
from ..io import write_atomic
from ..runs import store
from ..runs.compile_cache import ensure_cache, source_hash


def key(free, radius, start, goal) -> str:
    text = repr((source_hash(), array_sha256(free), radius, tuple(map(float, start)), tuple(map(float, goal))))
    return hashlib.sha256(text.encode()).hexdigest()


def shortest(geo, start, goal):
    """``geo.shortest(start, goal)`` (a geodesic.Geodesic), from the store when it holds it."""
    folder = ensure_cache()
    if not folder:
        return geo.shortest(start, goal)
    k = key(geo.free, geo.radius, start, goal)
    path = Path(folder) / "optima" / f"{k}.opt"
    payload = store.unseal(path, k)
    if payload is not None:
        try:
            with np.load(io.BytesIO(payload)) as z:
                length, poly = float(z["length"]), z["poly"]
            return length, (None if not math.isfinite(length) else poly)
        except Exception:   # checked, yet unreadable (another numpy): compute afresh
            pass
    length, poly = geo.shortest(start, goal)
    try:
        buf = io.BytesIO()
        np.savez(buf, length=length, poly=np.zeros((0, 2)) if poly is None else poly)
        write_atomic(path, lambda tmp: Path(tmp).write_bytes(store.seal(k, buf.getvalue())))
        store.evict(folder, keep=path)
    except Exception:
        pass   # an unwritable cache costs the next command the computation, not this one
    return length, poly
