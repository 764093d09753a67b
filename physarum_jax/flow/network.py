"""Tero's adaptive tube network (Tero, Kobayashi & Nakagaki, J. Theor. Biol. 244, 2007,
553-564): a pure step, jit- and vmap-compiled across queries and parameter sets.

Each edge e of the graph (graph.py) is a tube of length L_e and conductivity D_e.  A step:

1. **Kirchhoff**: the potentials p that carry the current I0 from the source node to the
   sink node through the conductances D / L (kirchhoff.py), a tube below ``cut`` of the widest
   counting as 0; the flux Q_e = D_e / L_e (p_i - p_j).
2. **Adapt**: dD/dt = f(|Q| / I0) - gamma D, one explicit Euler step of ``dt``, with
   Tero's sigmoid f(q) = (1 + a) q^mu / (1 + a q^mu) (so f(1) = 1: a tube carrying the whole
   current holds D = 1 / gamma) or Bonifaci's linear f(q) = q (Bonifaci, Mehlhorn & Varma,
   J. Theor. Biol. 309, 2012, 121-133); then D >= ``floor``.

Tubes that carry flux thicken, the others wither: what is left is the path.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from .kirchhoff import SOLVERS, solver

# name: (default, source, valid range (lo, hi) inclusive).  The one place these numbers live.
FLOW_DEFAULTS = {
    "mu": (2.0, "Tero 2007: the exponent of f; mu > 1 gives the sigmoid that selects one path", (0.1, 8.0)),
    "a": (1.0, "ours: the sigmoid's saturation, so that f(1) = 1 (a tube carrying I0 holds D = 1/gamma)",
          (1e-6, 1e6)),
    "gamma": (1.0, "Tero 2007: the decay rate of D (the model's time unit)", (1e-6, 1e3)),
    "current": (1.0, "Tero 2007: I0, the flux from the source to the sink (the unit of Q)", (1e-6, 1e6)),
    "dt": (0.5, "ours: the Euler step; 1.0 froze kinked lines in corridors 20 cells wide", (1e-4, 1.0)),
    "floor": (1e-12, "ours: the least D, so that no tube's conductance is 0 and L stays invertible",
              (0.0, 1e-3)),
    "cut": (1e-6, "ours: a tube whose conductance D / L is below this share of the widest carries no flux "
            "and leaves the Kirchhoff solve (it could not grow back: its f is below 1e-6), so the "
            "factorisation shrinks as the network withers", (0.0, 1e-3)),
    "noise": (0.01, "ours: the initial D is 1 times (1 + noise U(-1, 1)), drawn from the seed, so "
              "that equal-length routes (an octile grid is full of them) do not stay tied", (0.0, 0.5)),
}
UNITS = {"mu": "-", "a": "-", "gamma": "1/time", "current": "flux", "dt": "time", "floor": "conductivity",
         "cut": "fraction", "noise": "fraction"}
RULES = ("tero", "bonifaci")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FlowParams:
    """Traced parameters: float32 scalars, and a per-node cost that scales the tube lengths."""

    mu: jax.Array
    a: jax.Array
    gamma: jax.Array
    current: jax.Array
    dt: jax.Array
    floor: jax.Array
    cut: jax.Array
    noise: jax.Array
    cost: jax.Array   # (N,) float32, each node's length factor (1: the map's own lengths)


@dataclasses.dataclass(frozen=True)
class FlowStatic:
    """What a change recompiles: the update rule and the Kirchhoff solver."""

    rule: str = "tero"         # RULES
    solver: str = "direct"     # kirchhoff.SOLVERS
    cg_tol: float = 1e-6       # ours: the cg solver's relative residual


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FlowState:
    conductivity: jax.Array   # (E,) float32, D of each tube
    flux: jax.Array           # (E,) float32, Q of the last step, from edge end i to end j (units of I0)
    potential: jax.Array      # (N,) float32, p of the last step (sink = 0)
    t: jax.Array              # () int32, steps done
    source: jax.Array         # () int32, the node the current enters
    sink: jax.Array           # () int32, the node it leaves (grounded)


def check_flow_overrides(src, overrides: dict):
    for key, value in overrides.items():
        if key not in FLOW_DEFAULTS:
            raise InputError(src, f"unknown flow parameter {key!r}; known: {', '.join(FLOW_DEFAULTS)}")
        lo, hi = FLOW_DEFAULTS[key][2]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(src, f"parameter {key} must be a number, got {value!r}")
        if not (math.isfinite(value) and lo <= value <= hi):
            raise InputError(src, f"parameter {key}={value} out of range [{lo}, {hi}]")


def make_flow_params(graph, overrides: dict | None = None, src="--param", cost=None) -> FlowParams:
    """FlowParams of the defaults with ``overrides`` (checked); ``cost``: (N,) node costs (1)."""
    overrides = dict(overrides or {})
    check_flow_overrides(src, overrides)
    vals = {k: jnp.float32(overrides.get(k, d[0])) for k, d in FLOW_DEFAULTS.items()}
    c = np.ones(graph.n_nodes, np.float32) if cost is None else np.asarray(cost, np.float32)
    return FlowParams(**vals, cost=jnp.asarray(c))


def flow_params_to_dict(p: FlowParams) -> dict:
    return {k: float(getattr(p, k)) for k in FLOW_DEFAULTS}


class FlowModel:
    """The model on one graph: ``init(params, source, sink, key)`` and the pure ``step(state, params)``."""

    def __init__(self, graph, static: FlowStatic = FlowStatic()):
        if static.rule not in RULES:
            raise InputError("--rule", f"unknown rule {static.rule!r}; use one of {', '.join(RULES)}")
        if static.solver not in SOLVERS:
            raise InputError("--solver", f"unknown solver {static.solver!r}; use one of {', '.join(SOLVERS)}")
        self.graph, self.static = graph, static
        self.potentials = solver(static.solver, graph, static.cg_tol)
        self._i, self._j = jnp.asarray(graph.edges[:, 0]), jnp.asarray(graph.edges[:, 1])
        self._length = jnp.asarray(graph.length)

    def lengths(self, params):
        """(E,) float32 tube lengths: the graph's, times the mean cost of their two ends."""
        return self._length * 0.5 * (params.cost[self._i] + params.cost[self._j])

    def init(self, params, source, sink, key) -> FlowState:
        e = self.graph.n_edges
        d = 1.0 + params.noise * jax.random.uniform(key, (e,), jnp.float32, -1.0, 1.0)
        return FlowState(d.astype(jnp.float32), jnp.zeros(e, jnp.float32), jnp.zeros(self.graph.n_nodes, jnp.float32),
                         jnp.int32(0), jnp.int32(source), jnp.int32(sink))

    def adaptation(self, q, params):
        """f(q), q = |Q| / I0: Tero's sigmoid or Bonifaci's linear rule."""
        if self.static.rule == "bonifaci":
            return q
        qm = jnp.exp(params.mu * jnp.log(jnp.maximum(q, 1e-30)))   # q ** mu, with a finite d/dmu at q = 0
        return (1.0 + params.a) * qm / (1.0 + params.a * qm)

    def step(self, state: FlowState, params: FlowParams) -> FlowState:
        w = state.conductivity / self.lengths(params)
        w = jnp.where(w >= params.cut * jnp.max(w), w, 0.0)   # withered tubes: out of the solve
        p = self.potentials(w, params.current, state.source, state.sink, state.potential)
        flux = w * (p[self._i] - p[self._j])
        f = self.adaptation(jnp.abs(flux) / params.current, params)
        d = state.conductivity + params.dt * (f - params.gamma * state.conductivity)
        d = jnp.maximum(d, params.floor)
        return FlowState(d, flux / params.current, p, state.t + 1, state.source, state.sink)

    def advance(self, n_steps):
        """``advance(states, params) -> states``: ``n_steps`` steps of a batch (leading axis)."""
        def one(s, p):
            return jax.lax.fori_loop(0, n_steps, lambda _, x: self.step(x, p), s)
        return jax.jit(jax.vmap(one))

    def dissipation(self, state: FlowState, params: FlowParams):
        """The network's dissipation sum_e L_e Q_e^2 / D_e (units of I0^2), a smooth reading of it."""
        q = state.flux * params.current
        return jnp.sum(self.lengths(params) * q ** 2 / state.conductivity)
