"""The per-machine store's entries and bounds: self-checking entries, a size cap with
least-recently-used eviction, and what ``physarum-jax cache info|clear`` report and do.

The store is the compilation cache's folder (``compile_cache.default_dir``).  It holds the
executables of ``compile_cache`` (``executables/*.exe``), the optima of
``stats.optimum_store`` (``optima/*.opt``) and JAX's own persistent compilation cache
(``*-cache`` files at the top).  Each of our entries is :func:`seal`\\ ed: a header line with
its full key and the sha256 of its payload.  :func:`unseal` checks both before a payload is
used (the executables are pickles, run on load), so an entry written over by another
program's bytes, truncated, or damaged is never trusted: it is dropped with one warning line,
and the caller computes it afresh and writes it again.

The cap is ``$PHYSARUM_JAX_CACHE_MAX`` (bytes, or with a unit: ``500M``, ``4G``; default
:data:`DEFAULT_CAP`).  After every write, :func:`evict` deletes the entries least recently
used (a load of ours touches its entry's time) until the folder fits, as ccache and pip's
cache do.  JAX's entries count towards the cap and are evicted the same way, by the time
they were written.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
import re
import sys

from ..errors import InputError

MAGIC = b"physarum-jax store entry\n"
DEFAULT_CAP = 4 * 1024 ** 3   # ours: 4 GiB, about 2,500 programs of Fig. 1's size
_UNITS = {"": 1, "K": 1024, "M": 1024 ** 2, "G": 1024 ** 3, "T": 1024 ** 4}


def cap_bytes() -> int:
    """The store's size cap in bytes, from ``$PHYSARUM_JAX_CACHE_MAX``."""
    text = os.environ.get("PHYSARUM_JAX_CACHE_MAX", "").strip()
    if not text:
        return DEFAULT_CAP
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([KMGT]?)(?:i?B)?", text, flags=re.I)
    if not m:
        raise InputError("PHYSARUM_JAX_CACHE_MAX", f"expected a size such as 500M or 4G, got {text!r}")
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def seal(key: str, payload: bytes) -> bytes:
    """An entry's bytes: the magic line, a header with ``key`` and the payload's sha256, the payload."""
    head = json.dumps({"key": key, "sha256": hashlib.sha256(payload).hexdigest(), "bytes": len(payload)})
    return MAGIC + head.encode() + b"\n" + payload


def unseal(path: Path, key: str) -> bytes | None:
    """The payload of entry ``path`` if it is whole and belongs to ``key``, else None.  A
    missing entry is a plain miss; a damaged or mismatched one is removed, with one warning."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        return _reject(path, f"cannot be read ({e.strerror or e})")
    if not data.startswith(MAGIC):
        return _reject(path, "is damaged (not a store entry)")
    head, sep, payload = data[len(MAGIC):].partition(b"\n")
    try:
        meta = json.loads(head)
    except ValueError:
        meta = None
    if not sep or not isinstance(meta, dict):
        return _reject(path, "is damaged (bad header)")
    if meta.get("key") != key:
        return _reject(path, "belongs to another entry (its key differs)")
    if meta.get("bytes") != len(payload) or meta.get("sha256") != hashlib.sha256(payload).hexdigest():
        return _reject(path, "is damaged (checksum mismatch)")
    touch(path)
    return payload


def _reject(path, why):
    print(f"physarum-jax: warning: store entry {path} {why}; computing it afresh", file=sys.stderr)
    try:
        path.unlink()
    except OSError:
        pass
    return None


def touch(path: Path):
    """Mark an entry as used now (its modification time is its last use)."""
    try:
        os.utime(path)
    except OSError:
        pass


def _groups(folder: Path):
    """[(last use, bytes, [paths])] of every entry: ours by file, JAX's by key (its ``-cache``
    file with its ``-atime`` companion, when JAX keeps one)."""
    out = []
    for sub, pattern in (("executables", "*.exe"), ("optima", "*.opt")):
        for p in (folder / sub).glob(pattern):
            try:
                st = p.stat()
            except OSError:
                continue
            out.append((st.st_mtime, st.st_size, [p]))
    for p in folder.glob("*-cache"):
        atime = p.with_name(p.name[:-len("-cache")] + "-atime")
        paths = [p] + ([atime] if atime.exists() else [])
        try:
            sts = [q.stat() for q in paths]
        except OSError:
            continue
        out.append((max(s.st_mtime for s in sts), sum(s.st_size for s in sts), paths))
    return out


def evict(folder, cap: int | None = None, keep: Path | None = None) -> int:
    """Delete the least recently used entries until the store holds at most ``cap`` bytes
    (never ``keep``, the entry just written); returns the bytes freed."""
    folder = Path(folder)
    cap = cap_bytes() if cap is None else cap
    groups = sorted(_groups(folder), key=lambda g: g[0])
    total = sum(g[1] for g in groups)
    freed = 0
    for _, size, paths in groups:
        if total - freed <= cap:
            break
        if keep is not None and keep in paths:
            continue
        for p in paths:
            try:
                p.unlink()
            except OSError:
                pass
        freed += size
    return freed


def info(folder) -> dict:
    """The store's folder, entries by kind, size and cap."""
    folder = Path(folder)
    groups = _groups(folder) if folder.is_dir() else []
    kinds = {"programs": 0, "optima": 0, "jax_cache": 0}
    for _, _, paths in groups:
        p = paths[0]
        kinds["programs" if p.suffix == ".exe" else "optima" if p.suffix == ".opt" else "jax_cache"] += 1
    return {"path": str(folder), "entries": sum(kinds.values()), **kinds,
            "bytes": sum(g[1] for g in groups), "cap_bytes": cap_bytes()}


def clear(folder) -> dict:
    """Remove every entry of the store, and nothing else: the folder may be one the user
    named, so only our entries and JAX's cache files go.  Returns what was there."""
    folder = Path(folder)
    before = info(folder)
    for _, _, paths in _groups(folder) if folder.is_dir() else []:
        for p in paths:
            p.unlink(missing_ok=True)
    for p in folder.glob("*-atime"):   # companions whose entry was already gone
        p.unlink(missing_ok=True)
    return before
