"""The step: project stimuli, motor stage, sensory stage, diffuse, adapt the population."""
from __future__ import annotations

import dataclasses
import functools

import jax
from jax import lax

from ..digest import array_sha256
from . import chemotaxis, field, motion, population, sensing
from .params import Params, Static, make_params
from .rng import draws
from .state import Geometry, State, init_state, make_geometry, obstacle_box


class fusion_boundary:   # noqa: N801 - used as the function ``own``
    """``own(f, *args)``: ``f(*args)`` computed into a buffer of its own when ``on``, else
    plainly; ``bool(own)`` says which (field.window_sum picks its pass by it).  XLA:CPU
    otherwise fuses an elementwise producer into each gather that reads it: a gather whose
    indices are computed in its own loop runs several times slower than one reading them
    from memory (docs/performance.md).  The field after projection and deposit needs no
    boundary of its own: diffusion's column pass reads it through one, so XLA computes it
    once, in one pass, and the sensor gathers read that buffer.  A ``cond`` on the step
    counter, which is never batched, is a fusion boundary that survives vmap
    (``optimization_barrier`` is removed before fusion on CPU)."""

    def __init__(self, step, on):
        self.step, self.on = step, on

    def __bool__(self):
        return self.on

    def __call__(self, f, *args):
        if not self.on:
            return f(*args)
        return lax.cond(self.step >= 0, lambda a: f(*a), lambda a: f(*a), args)


def see_through(geom: Geometry, occluders: str):
    """(H, W) bool: the px a sensor sees through with occlusion on (Static.occluders): every
    passable px ("all"), or every px but the walls joined to the lattice edge ("edge")."""
    return geom.passable if occluders == "all" else ~geom.absorbing


def make_step(static: Static, geom: Geometry):
    """Return the pure ``step(state, key) -> state`` for one arena."""
    blob = chemotaxis.mode_of(static.chemotaxis_source)   # grow mode's hooks, or the paper's blob

    def step(state: State, key) -> State:
        p, s = state.params, state.t + 1   # s: the step being executed, 1-based
        d = draws(key)
        own = fusion_boundary(s, static.fusion_boundaries)
        reached = blob.target_covered(state.occ, p)   # grow mode: read at the start of the step

        trail = field.project(state.trail, geom, state.occ, p, s, static.exposure_window, static.exposure_box,
                              static.exposure_unit, own)
        agents, occ, entered = motion.motor_stage(
            agents=state.agents, occ=state.occ, passable=geom.passable, step_size=p.step_size, draws=d,
            claim=static.claim, rounds=static.claim_rounds, own=own)
        trail = field.deposit(trail, entered, p.deposit)
        agents = sensing.sensory_stage(trail=blob.sensed(trail, p, reached), agents=agents, params=p, draws=d,
                                       edge=static.edge, own=own, clear=see_through(geom, static.occluders),
                                       occlusion=static.occlusion_samples)
        trail = field.diffuse(trail, p.damping, static.diffusion_window, static.edge, geom.absorbing,
                              p.wall_absorption, own)
        agents, next_id, occ, lost = population.adapt_stage(
            step=s, agents=agents, next_id=state.next_id, occ=occ, passable=geom.passable, room=geom.room, draws=d,
            params=blob.adapting(p, reached),
            window=static.adapt_window, claim=static.claim, removal=static.removal, own=own)

        return State(agents=agents, occ=occ, trail=trail, t=s, overflow=state.overflow + lost, next_id=next_id,
                     params=p)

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
        # A growing blob (grow mode) may come to hold every passable px; compaction keeps the
        # cost to the live population (batch.py).
        cap = capacity or (int(arena.passable.sum()) if arena.emitter else int(arena.population * 1.05) + 64)
        static_kw.setdefault("chemotaxis_source", arena.emitter)
        static_kw.setdefault("exposure_box", obstacle_box(arena.obstacle))
        # The fusion boundaries were measured on XLA:CPU only; elsewhere they stay off.
        static_kw.setdefault("fusion_boundaries", jax.default_backend() == "cpu")
        static = Static(h, w, cap, claim=claim, **static_kw)
        return cls(arena, static, make_geometry(arena, static.wall_depth, static.adapt_window))

    def with_capacity(self, capacity: int) -> "Model":
        """The same model with ``capacity`` agent slots (a re-packed batch's program)."""
        if capacity == self.static.capacity:
            return self
        return Model(self.arena, dataclasses.replace(self.static, capacity=capacity), self.geom)

    def params(self, overrides=None, src="parameters") -> Params:
        return make_params(self.arena, overrides, src)

    @functools.cached_property
    def fingerprint(self) -> str:
        """What the model's programs close over (static config, initial population, a digest of
        the geometry): part of the executable store's key (compile_cache.py)."""
        geometry = array_sha256(*(getattr(self.geom, f.name) for f in dataclasses.fields(self.geom)))
        return repr((self.static, self.arena.population, geometry))

    @functools.cached_property
    def step(self):
        return make_step(self.static, self.geom)

    def init(self, key, params: Params | None = None) -> State:
        return init_state(key, self.geom, self.static, params if params is not None else self.params(),
                          self.arena.population)
