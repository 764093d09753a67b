"""What an output folder was made from: versions, platform, input digests, every resolved
parameter, seeds, steps and the command line (``manifest.json``)."""
from __future__ import annotations

import importlib.metadata as md
import os
from pathlib import Path
import platform
import subprocess
import sys

import jax

from ..digest import file_sha256

PACKAGES = ("physarum-jax", "jax", "jaxlib", "numpy", "scipy", "scikit-image", "optax", "numba")


def git_commit():
    """The commit of the source tree the package runs from, or None (an installed wheel)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def cpu_model() -> str:
    """The processor's model name (Linux: /proc/cpuinfo), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment() -> dict:
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    return {"versions": versions, "git_commit": git_commit(), "python": sys.version.split()[0],
            "platform": platform.platform(), "cpu": cpu_model(), "cores": os.cpu_count(),
            "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()], "device_count": jax.device_count(),
            "process_count": jax.process_count(), "process_index": jax.process_index()}


def input_digests(paths) -> dict:
    """{path: sha256} of every input file that exists (arena PNG, sidecar, map, scen, spec)."""
    return {str(p): file_sha256(p) for p in paths if p is not None and Path(p).is_file()}


def arena_inputs(arena) -> list:
    """The files an arena was read from: its PNG or .map and its sidecar."""
    return [arena.path, arena.sidecar]


def make_manifest(command, inputs, params, seeds, steps, **extra) -> dict:
    """``params``: one dict of resolved scalar parameters per run (or one for all)."""
    return {"command": command, **environment(), "inputs": input_digests(inputs), "params": params,
            "seeds": list(seeds), "steps": steps, **extra}
