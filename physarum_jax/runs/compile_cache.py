"""Compile once per machine: JAX's persistent compilation cache, and a store of whole
executables beside it.

A run compiles one program per capacity bucket (batch.py).  JAX's cache saves XLA's compile
but not the tracing and lowering before it, which for our vmapped step cost about 0.7 s per
program (more than the compile it saves).  So each compiled program is also serialised whole
(``jax.experimental.serialize_executable``) under a key of everything it was built from:
this package's source, JAX's version and configuration, the devices, the model and the
argument signature (:func:`executable_key`).  A second identical command, or any later
chunk, group or command with the same program, then loads it without tracing, and a
compacted run loads its next bucket's program on a background thread (:func:`prefetch`).
Where executables are stored, a program loaded or compiled once is also kept for the rest of
the process (:func:`remembered`), so a sweep's or a tuning run's later calls of ``run_batch``
load nothing at all (with the store off, or several processes, each call compiles as before).

The folder is ``$PHYSARUM_JAX_CACHE`` if set (``off`` turns both caches off), else
``$XDG_CACHE_HOME/physarum-jax/xla`` (``~/.cache/physarum-jax/xla``); executables go to its
``executables/`` subfolder.  A cache folder set by the user through JAX's own
``jax_compilation_cache_dir`` is left as it is and used the same way.  A damaged or
unreadable entry, or one whose key or checksum is not its own (``store.unseal``), is compiled
afresh with one warning line and stored again (:func:`compiled`); with several processes
(``jax.distributed``) executables are not stored.  The folder is kept under its size cap
(``store.evict``).
"""
from __future__ import annotations

import collections
import concurrent.futures
import functools
import hashlib
import os
from pathlib import Path
import pickle
import time

import jax
from jax.experimental import serialize_executable
import jaxlib

from ..io import write_atomic
from . import store

_DONE = False


def default_dir() -> Path | None:
    env = os.environ.get("PHYSARUM_JAX_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("off", "0", "") else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "physarum-jax" / "xla"


def ensure_cache():
    """Turn the cache on once per process (idempotent); returns the folder or None."""
    global _DONE
    current = jax.config.jax_compilation_cache_dir
    if _DONE or current:
        _DONE = True
        return current
    folder = default_dir()
    if folder is not None:
        store.cap_bytes()   # a malformed $PHYSARUM_JAX_CACHE_MAX is one line now, not a silent no-cap later
    _DONE = True
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None   # an unwritable home: run without the cache rather than fail
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Cache every program: ours compile in seconds on CPU, below JAX's default threshold of 1 s.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return str(folder)


def executable_dir() -> Path | None:
    """Where whole executables are stored (in XLA's cache folder); None when caching is off."""
    xla = ensure_cache()
    return None if not xla else Path(xla) / "executables"


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """sha256 of this package's Python source: any change to the code is a new program."""
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(f.relative_to(Path(__file__).parent).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _environment():
    """What beyond our code and arguments decides a program: JAX, its flags, the devices."""
    config = sorted((k, repr(v)) for k, v in jax.config.values.items() if "cache" not in k and "log" not in k)
    devices = [(d.platform, d.device_kind, d.id) for d in jax.devices()]
    return (jax.__version__, jaxlib.__version__, jax.default_backend(), devices, jax.process_count(),
            os.environ.get("XLA_FLAGS", ""), config)


def executable_key(fingerprint, args) -> str:
    """The store's key of a program built from ``fingerprint`` (a repr-able description of
    everything the traced function closes over) and called on ``args``."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    sig = [(tuple(x.shape), str(x.dtype), str(getattr(x, "sharding", None))) for x in leaves]
    text = repr((source_hash(), _environment(), fingerprint, str(tree), sig))
    return hashlib.sha256(text.encode()).hexdigest()


_XLA_HITS = [0]


def _count_xla_hits(event, **_):
    if event == "/jax/compilation_cache/cache_hits":
        _XLA_HITS[0] += 1


jax.monitoring.register_event_listener(_count_xla_hits)


def trace_and_lower(fn, args, name):
    """``fn`` jitted under ``name``, traced and lowered for ``args``."""
    named = functools.wraps(fn)(lambda *a: fn(*a))
    named.__name__ = named.__qualname__ = name
    return jax.jit(named).lower(*args)


def _entry(args, fingerprint) -> Path | None:
    """The store's file for this program, or None where executables are not stored."""
    folder = executable_dir()
    if folder is None or jax.process_count() > 1:
        return None
    return folder / f"{executable_key(fingerprint, args)}.exe"


def _load(path: Path | None):
    """The executable stored at ``path`` loaded onto its devices, or None (no store; absent,
    damaged or from an incompatible runtime).  Never traces or compiles, so it may run on a
    thread of its own (:func:`prefetch`)."""
    if path is None:
        return None
    payload = store.unseal(path, path.stem)   # whole, and this program's: checked before unpickling
    if payload is None:
        return None
    try:
        ids, blob = pickle.loads(payload)
        by_id = {d.id: d for d in jax.devices()}
        return serialize_executable.deserialize_and_load(*blob, execution_devices=[by_id[i] for i in ids])
    except Exception:
        return None


# Programs this process has loaded or compiled, by store entry, most recent last.  Each load is
# 0.17-0.37 s of XLA rebuilding the program, which a later ``run_batch`` call (a sweep's next
# chunk, a tuning generation) would otherwise pay again for every capacity bucket.
_MEMO: collections.OrderedDict = collections.OrderedDict()
MEMO_SIZE = 64   # ours: programs kept (a few MB each); a compacted run uses one per bucket


def remembered(path: Path):
    """The executable of store entry ``path`` if this process holds it already, else None."""
    exe = _MEMO.get(path)
    if exe is not None:
        _MEMO.move_to_end(path)
    return exe


def _remember(path: Path, exe):
    _MEMO[path] = exe
    _MEMO.move_to_end(path)
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)


def forget_loaded():
    """Drop the programs this process holds, as a new process starts (the benchmark times a
    repeated command this way: it loads every program from the store again)."""
    _MEMO.clear()


_LOADER = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="physarum-load")


def prefetch(args, fingerprint) -> concurrent.futures.Future:
    """Start loading the stored program for ``args`` on a background thread; the future's
    result is the loaded executable, or None where the store does not hold it.  ``args`` may
    be arrays or ``jax.ShapeDtypeStruct``s with their shardings (the key reads only shapes,
    dtypes and shardings).  A load is 0.17-0.37 s of XLA rebuilding the program (Fig. 1's,
    on this project's CPU), which a run's next bucket then need not wait for.  A program this
    process holds already is not loaded again."""
    path = _entry(args, fingerprint)
    held = remembered(path) if path is not None else None
    if held is not None:
        done = concurrent.futures.Future()
        done.set_result(held)
        return done
    return _LOADER.submit(_load, path)


def compiled(fn, args, fingerprint, loaded=None):
    """``jax.jit(fn).lower(*args).compile()``: the one this process holds already
    (:func:`remembered`), else from the store when it holds the program (``loaded``: that
    executable already loaded, by :func:`prefetch`), else compiled; the process keeps it.

    On a miss the program is jitted under a name unique to its entry, so that XLA's cache holds
    it only if this entry was stored before and lost since (evicted, damaged, or holding another
    program's bytes). On XLA:CPU an executable loaded from XLA's cache serialises without its
    kernels (the loaded entry then fails with "Function ... not found"), so in that case the
    program is compiled once more under a fresh name, and that one is stored."""
    path = _entry(args, fingerprint)
    if path is None:
        return jax.jit(fn).lower(*args).compile()
    exe = remembered(path)
    if exe is None:
        exe = loaded if loaded is not None else _load(path)
    if exe is not None:
        _remember(path, exe)
        return exe
    key = path.stem
    lowered = trace_and_lower(fn, args, f"physarum_{key[:16]}")
    hits = _XLA_HITS[0]   # after tracing, which may compile (and hit) small eager programs of its own
    exe = lowered.compile()
    if _XLA_HITS[0] != hits:
        # This entry was stored once and is gone (evicted, damaged, another program's): XLA's
        # copy cannot be stored, so compile it once more under a name XLA's cache has not seen.
        exe = trace_and_lower(fn, args, f"physarum_{key[:16]}_{time.time_ns()}").compile()
    _remember(path, exe)
    try:   # atomic: a concurrent reader sees the whole entry or none
        ids = [d.id for d in exe.runtime_executable().local_devices()]   # the program's devices, in order
        blob = store.seal(path.stem, pickle.dumps((ids, serialize_executable.serialize(exe))))
        write_atomic(path, lambda tmp: Path(tmp).write_bytes(blob))
        store.evict(path.parent.parent, keep=path)
    except Exception:
        pass   # a full or read-only disk costs the next command a compile, not this run
    return exe
