"""Resumable chunked runs: every finished chunk's state and snapshots go to disk.

The directory holds ``plan.json`` (what is being run), ``state.npz`` (after the last saved
chunk) and ``snaps_XXXX.npz`` (each chunk's snapshots).  A rerun with the same plan resumes
after the last chunk; a different plan in the same directory is refused.
"""
from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..digest import array_sha256
from ..errors import InputError
from ..io import make_folder, read_npz, write_atomic, write_text
from ..model.params import array_digests, params_to_dict
from .rollout import Snapshots


def discard(out):
    """Remove the checkpoint of the output folder ``out`` (``--restart``: start again)."""
    import shutil
    shutil.rmtree(Path(out) / "checkpoint", ignore_errors=True)


# --- one state on disk -------------------------------------------------------------------

def _named_leaves(tree):
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}


def save_checkpoint(path, state, extra: dict | None = None):
    """Write a state (and JSON ``extra``) atomically (io.write_atomic) to ``path`` (.npz)."""
    path = Path(path)
    arrays = {f"state{k}": v for k, v in _named_leaves(state).items()}
    arrays["meta"] = np.frombuffer(json.dumps(extra or {}).encode(), np.uint8)
    write_atomic(path, lambda tmp: np.savez(tmp, **arrays))


def load_checkpoint(path, like_state):
    """Read a checkpoint written by :func:`save_checkpoint`; ``like_state`` gives the tree
    structure, or is a function of the checkpoint's JSON ``extra`` that returns it.

    Run keys are not stored: they are derived from the seeds (rollout.seed_keys)."""
    path = Path(path)
    data = read_npz(path, "checkpoint")

    def damaged(why):
        return InputError(path, f"damaged checkpoint ({why}); rerun with --restart to discard it")
    try:
        meta = json.loads(bytes(data["meta"]).decode())
    except (KeyError, UnicodeDecodeError, ValueError) as e:
        raise damaged(f"{e.__class__.__name__} reading its meta") from None
    if callable(like_state):
        like_state = like_state(meta)
    leaves = []
    for k, ref in _named_leaves(like_state).items():
        v = data.get(f"state{k}")
        if v is None:
            raise damaged(f"no field {k}")
        if v.shape != ref.shape or v.dtype != ref.dtype:
            raise InputError(path, f"checkpoint field {k} is {v.dtype}{v.shape}, expected {ref.dtype}{ref.shape}")
        leaves.append(jnp.asarray(v))
    state = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(like_state), leaves)
    return state, meta


def check_plan(directory, plan) -> bool:
    """Whether the checkpoint folder ``directory`` starts afresh: its ``plan.json`` (what is
    being run) is written where there is none, and True returned; where one is there it must
    equal ``plan`` (False: resume), else a damaged or different plan is one InputError."""
    plan_file = Path(directory) / "plan.json"
    if not plan_file.exists():
        write_text(plan_file, json.dumps(plan, indent=1))
        return True
    try:
        old = json.loads(plan_file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(plan_file, f"damaged checkpoint plan ({e.__class__.__name__}); "
                         "rerun with --restart to discard it") from None
    want = json.loads(json.dumps(plan))
    if old != want:
        diff = sorted(k for k in want if old.get(k) != want[k])
        raise InputError(directory, f"holds a different run (changed: {', '.join(diff)}); "
                         "use a new folder, or --restart to discard it")
    return False


class ChunkStore:
    def __init__(self, directory, model, seeds, plist, steps, every, n_chunk):
        self.dir = Path(directory)
        make_folder(self.dir)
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
        if check_plan(self.dir, self.plan):
            return None, 0, []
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
                raise InputError(f, f"damaged snapshots (no {e}); rerun with --restart to discard the "
                                 "checkpoint") from None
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
