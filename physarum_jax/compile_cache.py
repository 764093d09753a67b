"""JAX's persistent compilation cache, on by default: each program is compiled once per machine.

A run compiles one program per capacity bucket (batch.py); with the cache a second identical
command, or any later chunk or group, loads them instead.  The folder is
``$PHYSARUM_JAX_CACHE`` if set (``off`` turns the cache off), else
``$XDG_CACHE_HOME/physarum-jax/xla`` (``~/.cache/physarum-jax/xla``).  A cache folder set by
the user through JAX's own ``jax_compilation_cache_dir`` is left as it is.
"""
from __future__ import annotations

import os
from pathlib import Path

import jax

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
    _DONE = True
    folder = default_dir()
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
