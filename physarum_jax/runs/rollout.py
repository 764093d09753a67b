"""Rollouts: ``lax.scan`` over steps, snapshots every k steps (checkpoints: checkpoint.py).

Step ``t``'s key is ``fold_in(run_key, t)``, so a run's result depends only on (arena,
params, seed, steps): not on chunk size, batch size or slot, or a checkpoint/resume.
"""
from __future__ import annotations

import dataclasses

import jax
from jax import lax
import jax.numpy as jnp

from ..model.state import State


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


def make_advance(step, every: int, n_snaps: int, frames=True, field_frames=False, state_axes=None):
    """``advance(state, run_key) -> (state, Snapshots)`` running ``every * n_snaps`` steps.

    With ``state_axes`` (batch.state_axes) the state and the keys carry a batch axis, and the
    step and the snapshot are vmapped inside the loops: vmap then batches one step, not the
    loops round it (batching the loops re-traced the step: 0.15-0.25 s more tracing per
    program; docs/performance.md, *How the stages are made fast*)."""

    def step_at(s: State, run_key):
        return step(s, jax.random.fold_in(run_key, s.t))

    def snapshot(state: State):
        occ = state.occ if frames else jnp.zeros((0, 0), bool)
        tr = state.trail if field_frames else jnp.zeros((0, 0), jnp.float32)
        frac = jnp.sum(state.agents.moved) / jnp.maximum(state.population, 1)
        return Snapshots(state.t, state.population.astype(jnp.int32), frac.astype(jnp.float32), occ, tr)

    if state_axes is not None:
        step_at = jax.vmap(step_at, in_axes=(state_axes, 0), out_axes=state_axes)
        snapshot = jax.vmap(snapshot, in_axes=(state_axes,),
                            out_axes=Snapshots(t=None, population=0, moved=0, occ=0, trail=0))

    def advance(state: State, run_key):
        def block(state, _):
            state = lax.fori_loop(0, every, lambda _, s: step_at(s, run_key), state)
            return state, snapshot(state)

        return lax.scan(block, state, None, length=n_snaps)

    return advance
