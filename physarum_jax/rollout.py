"""Rollouts: ``lax.scan`` over steps, snapshots every k steps, chunked host driving, checkpoints.

Step ``t``'s key is ``fold_in(run_key, t)``, so a run's result depends only on (arena,
params, seed, steps): not on chunk size, batch size or slot, or a checkpoint/resume.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
from jax import lax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .io import read_npz, write_atomic
from .state import State


def seed_keys(seed):
    """(init_key, run_key) for an integer seed."""
    k = jax.random.key(seed)
    return jax.random.fold_in(k, 0), jax.random.fold_in(k, 1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Snapshots:
    """Recorded every ``every`` steps.  Leading axis: snapshot (then batch, under vmap)."""

    t: jax.Array           # (n,) int32 step after which the snapshot was taken
    population: jax.Array  # (n,) int32 alive agents
    moved: jax.Array       # (n,) float32 fraction of alive agents that moved in that step
    occ: jax.Array         # (n, H, W) bool occupancy, or (n, 0, 0) when frames are off
    trail: jax.Array       # (n, H, W) float32 field, or (n, 0, 0) when field frames are off


def make_advance(step, every: int, n_snaps: int, frames=True, field_frames=False):
    """``advance(state, run_key) -> (state, Snapshots)`` running ``every * n_snaps`` steps."""

    def advance(state: State, run_key):
        def one(_, s):
            return step(s, jax.random.fold_in(run_key, s.t))

        def block(state, _):
            state = lax.fori_loop(0, every, one, state)
            occ = state.occ if frames else jnp.zeros((0, 0), bool)
            tr = state.trail if field_frames else jnp.zeros((0, 0), jnp.float32)
            frac = jnp.sum(state.agents.moved) / jnp.maximum(state.population, 1)
            return state, Snapshots(state.t, state.population.astype(jnp.int32), frac.astype(jnp.float32), occ, tr)

        return lax.scan(block, state, None, length=n_snaps)

    return advance


# --- checkpoints ---------------------------------------------------------------------------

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

    Run keys are not stored: they are derived from the seeds (see :func:`seed_keys`)."""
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
