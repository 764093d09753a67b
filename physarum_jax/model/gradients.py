"""True gradients where they exist: the field dynamics.

With the agents' trajectories held fixed, the attractant field after K steps is a smooth
function of the projection, deposit, wall and obstacle strengths and the damping.
``record_agents`` runs the model and keeps what the field needs; ``replay_field`` rebuilds the
field from it as a pure function of Params, so ``jax.grad`` flows through projection,
deposit and diffusion.
"""
from __future__ import annotations

import jax
from jax import lax
import jax.numpy as jnp

from . import field
from .motion import cell_of, occupancy


def record_agents(model, state, run_key, steps):
    """Run ``steps`` steps; return (final state, occ (K, H, W) bool at each step's start,
    entered (K, H, W) bool: the cells moved into by each motor stage)."""
    step = model.step
    w = model.static.width

    def body(s, _):
        s2 = step(s, jax.random.fold_in(run_key, s.t))
        # Movers keep ``moved`` through the population stage (children start unmoved).
        return s2, (s.occ, occupancy(cell_of(s2.agents.pos, w), s2.agents.moved, s.occ.shape))

    return lax.scan(body, state, None, length=steps)


def replay_field(params, model, trail0, t0, occ, entered):
    """The field after replaying recorded agents under ``params`` (differentiable in params)."""
    geom, st = model.geom, model.static

    def body(trail, x):
        i, o, e = x
        trail = field.project(trail, geom, o, params, t0 + i + 1, st.exposure_window, st.exposure_box,
                              st.exposure_unit)
        trail = field.deposit(trail, e, params.deposit)
        return field.diffuse(trail, params.damping, st.diffusion_window, st.edge, geom.absorbing,
                             params.wall_absorption), None

    k = occ.shape[0]
    trail, _ = lax.scan(body, trail0, (jnp.arange(k), occ, entered))
    return trail
