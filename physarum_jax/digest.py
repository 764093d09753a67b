"""Content digests: sha256 of files and of arrays, the keys of stores, checkpoints and manifests."""
from __future__ import annotations

import hashlib

import numpy as np


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def array_sha256(*arrays) -> str:
    """sha256 of arrays' bytes, dtypes and shapes (one digest for all of them)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(a.tobytes() + str((a.dtype, a.shape)).encode())
    return h.hexdigest()
