"""What a tuning run (tune.py) keeps: its checkpoint after each generation, keyed by the
spec's content, the table of its generations, and the held-out comparison of its points."""
from __future__ import annotations

import csv
import hashlib
import io
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..digest import file_sha256
from ..errors import InputError
from ..io import make_folder, write_text
from ..runs.checkpoint import load_checkpoint, save_checkpoint
from .variability import t_interval


def compare(held, level=0.95):
    """Paired differences of each point against ``defaults`` on the same held-out seeds."""
    base = np.asarray(held["defaults"]["objective"])
    out = {}
    for label in held:
        if label != "defaults":
            m, lo, hi = t_interval(np.asarray(held[label]["objective"]) - base, level)
            out[f"{label}_minus_defaults"] = {"mean": m, "lo": lo, "hi": hi, "level": level}
    return out


class Checkpoint:
    """The tuning run's state after each generation, keyed by the spec's content."""

    def __init__(self, folder, tuner):
        self.dir = Path(folder)
        # (best_rule at its default is left out, so runs from before it keep their key)
        spec = {k: v for k, v in tuner.spec.items() if k != "arena" and (k, v) != ("best_rule", "pooled")}
        if spec.get("best_rule") == "every_arena":   # the strategy's ranking under it, so older runs do not resume
            spec["ranking"] = "feasibility"
        one = len(tuner.files) == 1   # (a one-arena run keeps the key it had before lists)
        digests = [file_sha256(f) for f in tuner.files]
        statics = [repr(m.static) for m in tuner.models]
        self.key = hashlib.sha256(json.dumps({"spec": spec, "arena": digests[0] if one else digests,
                                              "static": statics[0] if one else statics},
                                             sort_keys=True, default=str).encode()).hexdigest()
        self.tuner = tuner

    def resume(self):
        path = self.dir / "generation.npz"
        if not path.exists():
            return None, None
        like = self.tuner.es.init(jax.random.key(0), jnp.asarray(self.tuner.z0), self.tuner.es_params)
        state, meta = load_checkpoint(path, like)
        if meta.get("key") != self.key:
            raise InputError(self.dir, "holds a different tuning run (the spec or the arena changed); use a new "
                             "folder, or --restart to discard it")
        return state, meta["record"]

    def save(self, state, record):
        make_folder(self.dir)
        save_checkpoint(self.dir / "generation.npz", state, {"key": self.key, "record": record})


def write_generations(path, history):
    """generations.csv: one row per generation (physarum_jax.studies.results.load reads it)."""
    if not history:
        return
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(history[0]))
    w.writeheader()
    w.writerows(history)
    write_text(path, buf.getvalue())
