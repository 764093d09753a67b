"""The step: project stimuli, motor stage, sensory stage, diffuse, adapt the population."""
from __future__ import annotations

import dataclasses
import functools

import jax.numpy as jnp
from jax import lax

from . import field, motion, population, sensing
from .params import Params, Static, make_params
from .rng import agent_bits, priorities, random_directions, seeds, to_uniform
from .state import Geometry, State, init_state, make_geometry


def _own_buffer(step, f, *args):
    """``f(*args)``, computed into a buffer of its own.  XLA:CPU otherwise fuses an elementwise
    producer into each gather that reads it: the field (projection, deposit) is recomputed per
    sensor read, and a gather whose indices are computed in its own loop runs several times
    slower than one reading them from memory (measured: README, Performance).  A ``cond`` on
    the step counter, which is never batched, is a fusion boundary that survives vmap
    (``optimization_barrier`` is removed before fusion on CPU)."""
    return lax.cond(step >= 0, lambda a: f(*a), lambda a: f(*a), args)


def make_step(static: Static, geom: Geometry):
    """Return the pure ``step(state, key) -> state`` for one arena."""

    def step(state: State, key) -> State:
        p = state.params
        s = state.t + 1  # the step being executed, 1-based
        cap, shape = static.capacity, (static.height, static.width)
        sd = seeds(key, 8)
        own = functools.partial(_own_buffer, s)

        trail = field.project(state.trail, geom, state.occ, p, s, static.exposure_window,
                              static.exposure_obstacles)

        proposal = own(functools.partial(motion.propose, shape=shape), state.pos, state.heading, p.step_size)
        turn_bits = own(functools.partial(agent_bits, n=cap), sd[1])
        pos, heading, moved, cells, entered = motion.motor(
            state.pos, state.heading, proposal, state.alive, state.occ, geom.passable,
            priorities(sd[0], cap), random_directions(turn_bits), static.claim, rounds=static.claim_rounds)
        occ = motion.occupancy(cells, state.alive, shape)
        trail = own(field.deposit, trail, entered, p.deposit)

        sensors = own(functools.partial(sensing.sensor_cells, shape=shape, edge=static.edge), pos, heading, p)
        u_rule, u_side = own(lambda a, b: (to_uniform(agent_bits(a, cap)), to_uniform(agent_bits(b, cap))),
                             sd[2], sd[3])
        heading = sensing.sense(trail, sensors, heading, u_rule, u_side, p)

        trail = field.diffuse(trail, p.damping, static.diffusion_window, static.edge)

        alive, overflow = state.alive, state.overflow

        def div(args):
            pos, heading, alive, moved, occ = args
            out = population.divide(pos, heading, alive, moved, occ, geom.passable, p, sd[4:7],
                                    static.adapt_window, static.claim)
            return out[:5], out[5]

        (pos, heading, alive, moved, occ), lost = lax.cond(
            s % p.division_interval == 0, div, lambda a: (a, jnp.int32(0)), (pos, heading, alive, moved, occ))

        alive, occ = lax.cond(
            s % p.removal_interval == 0,
            lambda a: population.remove(pos, a[0], a[1], p, static.adapt_window,
                                        priorities(sd[7], cap) if static.removal == "sequential" else None),
            lambda a: a, (alive, occ))

        # An agent removed on the step it moved no longer counts as a mover.
        return State(pos=pos, heading=heading, alive=alive, moved=moved & alive, occ=occ, trail=trail,
                     t=s, overflow=overflow + lost, params=p)

    return step


@dataclasses.dataclass(frozen=True)
class Model:
    """An arena made runnable: static config, geometry, and the paper's parameters for it."""

    arena: object
    static: Static
    geom: Geometry

    @classmethod
    def build(cls, arena, capacity=None, claim="scatter", **static_kw) -> "Model":
        """``static_kw``: other :class:`Static` fields (windows, ``wall_depth``, ...)."""
        h, w = arena.shape
        # Ours: 5 % headroom for divisions (the blob only shrinks on the whole); overflow is counted.
        cap = capacity or int(arena.population * 1.05) + 64
        static_kw.setdefault("exposure_obstacles", bool(arena.obstacle.any()))
        static = Static(h, w, cap, claim=claim, **static_kw)
        return cls(arena, static, make_geometry(arena, static.wall_depth))

    def params(self, overrides=None, src="parameters") -> Params:
        return make_params(self.arena, overrides, src)

    @functools.cached_property
    def step(self):
        return make_step(self.static, self.geom)

    def init(self, key, params: Params | None = None) -> State:
        return init_state(key, self.geom, self.static, params if params is not None else self.params(),
                          self.arena.population)
