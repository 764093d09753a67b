"""Resumable chunked runs: every finished chunk's state and snapshots go to disk.

The directory holds ``plan.json`` (what is being run), ``state.npz`` (after the last saved
chunk) and ``snaps_XXXX.npz`` (each chunk's snapshots).  A rerun with the same plan resumes
after the last chunk; a different plan in the same directory is refused.
"""
from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from .errors import InputError
from .io import read_npz, write_atomic, write_text
from .manifest import array_sha256
from .params import array_digests, params_to_dict
from .rollout import Snapshots, load_checkpoint, save_checkpoint


class ChunkStore:
    def __init__(self, directory, model, seeds, plist, steps, every, n_chunk):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.plan = {
            "arena": model.arena.path, "population": model.arena.population,
            "static": repr(model.static), "seeds": list(seeds), "steps": steps, "every": every,
            "chunk_snapshots": n_chunk,
            "params": [jax.tree_util.tree_map(lambda x: np.asarray(x).tolist(), params_to_dict(p)) for p in plist],
            "arrays": [array_digests(p) for p in plist],
            "geometry": array_sha256(model.arena.kind, model.arena.sources),
        }

    def resume(self, fresh_state):
        """(state, chunks done, snapshots) of the saved run, or (None, 0, []).  ``fresh_state(cap)``
        gives a state of ``cap`` agent slots, whose structure the saved one must have."""
        plan_file = self.dir / "plan.json"
        if not plan_file.exists():
            write_text(plan_file, json.dumps(self.plan, indent=1))
            return None, 0, []
        try:
            old = json.loads(plan_file.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(plan_file, f"damaged checkpoint plan ({e.__class__.__name__}); "
                             "rerun with --restart to discard it") from None
        if old != json.loads(json.dumps(self.plan)):
            diff = sorted(k for k in self.plan if old.get(k) != json.loads(json.dumps(self.plan))[k])
            raise InputError(self.dir, f"holds a different run (changed: {', '.join(diff)}); "
                             "use a new folder, or --restart to discard it")
        ck = self.dir / "state.npz"
        if not ck.exists():
            return None, 0, []
        state, meta = load_checkpoint(ck, lambda meta: fresh_state(int(meta["capacity"])))
        done = meta["chunks_done"]
        snaps = []
        for i in range(-1, done):
            f = self.dir / f"snaps_{i + 1:04d}.npz"
            d = read_npz(f, "snapshots")
            try:
                snaps.append(Snapshots(d["t"], d["population"], d["moved"], d["occ"], d["trail"]))
            except KeyError as e:
                raise InputError(f, f"damaged snapshots (no {e}); rerun with --restart to discard the checkpoint") from None
        return state, done, snaps

    def save_initial(self, sn):
        self._save_snaps(0, sn)

    def _save_snaps(self, i, sn):
        write_atomic(self.dir / f"snaps_{i:04d}.npz", lambda tmp: np.savez_compressed(
            tmp, t=sn.t, population=sn.population, moved=sn.moved, occ=sn.occ, trail=sn.trail))

    def save(self, i, state, sn):
        self._save_snaps(i + 1, sn)
        save_checkpoint(self.dir / "state.npz", state, {"chunks_done": i + 1,
                                                       "capacity": int(np.shape(state.agents.alive)[-1])})
