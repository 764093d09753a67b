"""Traced model parameters (a pytree, sweepable by vmap) and static configuration.

Every default below is the paper's (Jones, appendix 6.1-6.3) unless marked "ours";
this table is the one place those numbers live.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..digest import array_sha256
from ..errors import InputError

NEVER = np.iinfo(np.int32).max  # step at which a never-happening event happens
MAX_OCCLUSION_SAMPLES = 64      # ours: the most samples per sensor ray (Static.occlusion_samples)

# name: (default, paper reference, valid range (lo, hi) inclusive)
PAPER_DEFAULTS = {
    "sensor_angle": (90.0, "6.2 SA, degrees", (0.0, 180.0)),
    "rotation_angle": (45.0, "6.2 RA, degrees", (0.0, 180.0)),
    "sensor_offset": (7.0, "6.2 SO, px", (0.0, 64.0)),
    "step_size": (1.0, "6.2 forward displacement, px", (0.0, 1.0)),
    "deposit": (5.0, "6.2 deposit on successful move, units", (-1e6, 1e6)),
    "source_strength": (6.375, "6.2 attractant projection, units/step", (-1e6, 1e6)),
    "wall_strength": (-6.375, "6.2 wall repellent projection, units/step", (-1e6, 1e6)),
    "wall_factor": (0.0, "ours: wall repellent off unless switched on (fig. 5)", (0.0, 1e6)),
    "obstacle_exposed": (-6.375, "6.2 repellent at exposed obstacle px, units/step", (-1e6, 1e6)),
    "obstacle_covered": (-0.006375, "6.2 suppressed repellent at covered obstacle px", (-1e6, 1e6)),
    "obstacle_factor": (1.0, "ours: scale of obstacle repellent (events may change it)", (0.0, 1e6)),
    "exposure_threshold": (0.0, "6.2 exposed iff agents in 11x11 window <= this (paper: none)", (0.0, 121.0)),
    "damping": (0.9, "6.2 diffusion damping per step", (0.0, 1.0)),
    "wall_absorption": (0.0, "ours: share of the trail on wall px joined to the lattice edge removed after "
                        "diffusion; 0 = Jones (diffusion crosses walls), 1 = such walls are sinks", (0.0, 1.0)),
    "division_interval": (10, "6.3 division test every N steps", (1, NEVER)),
    "division_min": (1.0, "6.3 an agent may divide if its 9x9 count is in [min, max]: min", (0.0, 81.0)),
    "division_max": (10.0, "6.3 upper end of the division range", (0.0, 81.0)),
    "removal_interval": (2, "6.3 removal test every N steps", (1, NEVER)),
    "removal_min": (0.0, "6.3 an agent survives if its 9x9 count is in [min, max]: min", (0.0, 81.0)),
    "removal_max": (79.0, "6.3 upper end of the survival range", (0.0, 81.0)),
    "random_side": (0.0, "ours: P(random side) when F is weakest; 0 = Jones's code, 1 = 2010 papers", (0.0, 1.0)),
    "adapt_free_share": (0.0, "ours: how far the division and removal ranges scale with the passable share of "
                         "the agent's window (1: walls and pillars are not space, so a window that cannot hold "
                         "more than removal_max agents still thins); 0 = Jones", (0.0, 1.0)),
    # Grow mode (plan --mode grow; chemotaxis.py): read only where the arena has an emitting target.
    "chemo_decay": (10.0, "ours: decay length of the target's chemo-attractant (screened diffusion), chosen on "
                    "the planner's training set", (1.0, 1e4)),
    "chemo_gain": (0.5, "ours: weight of the attractant's log field in what agents sense while the target is "
                   "uncovered, chosen on the planner's training set", (0.0, 1e3)),
    "chemo_covered": (0.2, "ours: share of chemo_gain left once the blob covers the target (0: the pull "
                      "stops), chosen on the planner's training set", (0.0, 1.0)),
    "grow_division_max": (20.0, "ours: upper end of the division range while the target is uncovered (about a "
                          "quarter of the 9x9 window, so the front outgrows the tail)", (0.0, 81.0)),
}
INT_PARAMS = {"division_interval", "removal_interval"}
# The unit of each traced parameter (attractant "units" are the paper's trail units).
UNITS = {"sensor_angle": "deg", "rotation_angle": "deg", "sensor_offset": "px", "step_size": "px/step",
         "deposit": "units", "source_strength": "units/step", "wall_strength": "units/step", "wall_factor": "-",
         "obstacle_exposed": "units/step", "obstacle_covered": "units/step", "obstacle_factor": "-",
         "exposure_threshold": "agents", "damping": "-", "wall_absorption": "fraction", "division_interval": "steps",
         "division_min": "agents", "division_max": "agents", "removal_interval": "steps", "removal_min": "agents",
         "removal_max": "agents", "random_side": "probability", "adapt_free_share": "fraction",
         "chemo_decay": "px", "chemo_gain": "units/px", "chemo_covered": "fraction", "grow_division_max": "agents"}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Schedule:
    """The sidecar's events as data, applied inside the compiled rollout (field.project).
    Steps are 1-based step numbers; NEVER pads an empty list."""

    source_off: jax.Array       # (S,) int32: step from which source k (1-based k = index + 1) projects nothing
    wall_step: jax.Array        # (E,) int32, ascending
    wall_factor: jax.Array      # (E,) float32: Params.wall_factor from that step on
    obstacle_step: jax.Array    # (E,) int32, ascending
    obstacle_factor: jax.Array  # (E,) float32: Params.obstacle_factor from that step on


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Params:
    """Traced parameters.  Scalars are float32 (intervals int32); schedules are per-arena arrays.

    Angles in degrees, distances in lattice px, concentrations in attractant units.
    """

    sensor_angle: jax.Array
    rotation_angle: jax.Array
    sensor_offset: jax.Array
    step_size: jax.Array
    deposit: jax.Array
    source_strength: jax.Array
    wall_strength: jax.Array
    wall_factor: jax.Array
    obstacle_exposed: jax.Array
    obstacle_covered: jax.Array
    obstacle_factor: jax.Array
    exposure_threshold: jax.Array
    damping: jax.Array
    wall_absorption: jax.Array
    division_interval: jax.Array
    division_min: jax.Array
    division_max: jax.Array
    removal_interval: jax.Array
    removal_min: jax.Array
    removal_max: jax.Array
    random_side: jax.Array
    adapt_free_share: jax.Array
    chemo_decay: jax.Array
    chemo_gain: jax.Array
    chemo_covered: jax.Array
    grow_division_max: jax.Array
    # Sources (data, so that K queries on one arena run as one vmapped batch).
    source_labels: jax.Array         # (H, W) int32: 0 none, k = source k (1-based)
    events: Schedule
    # Grow mode: (H, W) float32, px, the log of the target's chemo-attractant (chemotaxis.log_field,
    # from chemo_decay); (1, 1) zeros on an arena without an emitting target.
    target_field: jax.Array


SCALAR_FIELDS = tuple(PAPER_DEFAULTS)


def check_param_overrides(src, overrides: dict, where="[params]"):
    for key, value in overrides.items():
        if key not in PAPER_DEFAULTS:
            raise InputError(src, f"unknown parameter {key!r}; known: {', '.join(SCALAR_FIELDS)}", where)
        lo, hi = PAPER_DEFAULTS[key][2]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(src, f"parameter {key} must be a number, got {value!r}", where)
        if key in INT_PARAMS and value != int(value):
            raise InputError(src, f"parameter {key} must be an integer, got {value!r}", where)
        if not (math.isfinite(value) and lo <= value <= hi):
            raise InputError(src, f"parameter {key}={value} out of range [{lo}, {hi}]", where)


def make_params(arena=None, overrides: dict | None = None, src="parameters") -> Params:
    """Paper defaults, then the arena sidecar's [params] and events, then ``overrides``."""
    values = {k: v[0] for k, v in PAPER_DEFAULTS.items()}
    n_sources, events, labels = 1, (), np.zeros((1, 1), np.int32)   # no arena: no source anywhere
    if arena is not None:
        values.update(arena.params)
        n_sources, events, labels = arena.n_sources, arena.events, arena.sources
    if overrides:
        check_param_overrides(src, overrides, where="")
        values.update(overrides)
    scal = {k: jnp.asarray(v, jnp.int32 if k in INT_PARAMS else jnp.float32) for k, v in values.items()}
    field = np.zeros((1, 1), np.float32)
    if arena is not None and getattr(arena, "emitter", 0):
        from .chemotaxis import log_field
        field = log_field(arena.free_space, arena.sources == arena.emitter, values["chemo_decay"],
                          where=f"{src}: chemo_decay")
    return Params(**scal, source_labels=jnp.asarray(labels, jnp.int32), events=make_schedule(events, n_sources),
                  target_field=jnp.asarray(field))


def make_schedule(events, n_sources) -> Schedule:
    off = np.full(n_sources, NEVER, np.int32)
    wall, obst = [], []
    for ev in events:
        for k in ev.get("remove_sources", []):
            off[k - 1] = min(off[k - 1], ev["step"])
        if "wall_repellent" in ev:
            wall.append((ev["step"], ev["wall_repellent"]))
        if "obstacle_repellent" in ev:
            obst.append((ev["step"], ev["obstacle_repellent"]))

    def pad(lst):
        lst = lst or [(NEVER, 0.0)]
        return (jnp.asarray([s for s, _ in lst], jnp.int32), jnp.asarray([f for _, f in lst], jnp.float32))

    ws, wf = pad(wall)
    os_, of = pad(obst)
    return Schedule(source_off=jnp.asarray(off), wall_step=ws, wall_factor=wf, obstacle_step=os_, obstacle_factor=of)


def scheduled(base, steps, factors, t):
    """Piecewise-constant value: ``base`` until the first event step, then the latest event's factor."""
    hit = steps <= t
    idx = jnp.sum(hit) - 1
    return jnp.where(idx >= 0, factors[jnp.maximum(idx, 0)], base)


def params_to_dict(p: Params) -> dict:
    """Host-side plain dict of the scalar parameters (for manifests and metrics)."""
    return {k: np.asarray(getattr(p, k)).tolist() for k in SCALAR_FIELDS}


def array_digests(p: Params) -> dict:
    """sha256 of every non-scalar field (sources, event schedule): keys a resume by content."""
    out = {"source_labels": array_sha256(p.source_labels), "target_field": array_sha256(p.target_field)}
    for f in dataclasses.fields(p.events):
        out[f"events.{f.name}"] = array_sha256(getattr(p.events, f.name))
    return out


def _doc(default, doc):
    """A Static field with its meaning and source, read by :func:`parameter_tables`."""
    return dataclasses.field(default=default, metadata={"doc": doc})


@dataclasses.dataclass(frozen=True)
class Static:
    """Shape-setting configuration: changing any of it recompiles.  Hashable (a jit static arg)."""

    height: int = _doc(dataclasses.MISSING, "lattice rows, px (from the arena)")
    width: int = _doc(dataclasses.MISSING, "lattice columns, px (from the arena)")
    capacity: int = _doc(dataclasses.MISSING, "agent slots; dead slots are masked (the initial population + 5 %)")
    diffusion_window: int = _doc(3, "6.2 mean filter, px")
    adapt_window: int = _doc(9, "6.3 division / removal neighbourhood, px")
    exposure_window: int = _doc(11, "6.2 obstacle exposure window, px")
    exposure_unit: str = _doc("px", "what the window uncovers: 6.2 each obstacle px by its own window (px), or "
                                    "ours, a whole 8-connected obstacle once any px is (obstacle)")
    claim: str = _doc("scatter", "claim kernel: scatter-min (scatter) or sort-and-claim (sort); same winners")
    claim_rounds: int = _doc(4, "ours: claim rounds per motor stage; > 1 lets agents follow into cells vacated "
                                "in the same step, as in Jones's sequential update")
    wall_depth: int = _doc(1, "ours: wall repellent sites are wall px within this many px of the arena")
    removal: str = _doc("sequential", "ours: agents judged one at a time in random order (sequential, as "
                                      "Jones's update) or all at once (parallel)")
    edge: str = _doc("wall", "ours: the lattice edge as wall (trail beyond it is 0) or mirror (zero flux)")
    exposure_box: tuple = _doc((), "(y0, y1, x0, x1) half-open box round the exposure-mode obstacles, where "
                                   "alone their window is counted; () = none (from the arena)")
    occlusion_samples: int = _doc(0, "ours: sensors do not see through walls, sampled at this many points per "
                                     "ray (sensing.sensor_cells); 0 = Jones (they see through)")
    occluders: str = _doc("all", "ours: with occlusion, what blocks a sensor's view: every impassable px (all) "
                                 "or walls joined to the lattice edge (edge)")
    chemotaxis_source: int = _doc(0, "ours: grow mode, source k (1-based) emits the long-range chemo-attractant "
                                     "whose log field agents sense (chemotaxis.py); 0 = none (from the arena)")
    fusion_boundaries: bool = _doc(True, "CPU tactic: gather indices in buffers of their own (step.py); "
                                         "Model.build turns it on only on the CPU backend; no decision changes")

    def __post_init__(self):
        if self.claim not in ("scatter", "sort"):
            raise InputError("claim", f"unknown claim kernel {self.claim!r}; use 'scatter' or 'sort'")
        if self.removal not in ("sequential", "parallel"):
            raise InputError("removal", f"unknown removal order {self.removal!r}; use 'sequential' or 'parallel'")
        if self.occluders not in ("all", "edge"):
            raise InputError("occluders", f"unknown occluders {self.occluders!r}; use 'all' or 'edge'")
        if self.exposure_unit not in ("px", "obstacle"):
            raise InputError("exposure_unit", f"unknown exposure unit {self.exposure_unit!r}; use 'px' or 'obstacle'")
        if self.edge not in ("wall", "mirror"):
            raise InputError("edge", f"unknown lattice edge {self.edge!r}; use 'wall' or 'mirror'")
        if not (isinstance(self.claim_rounds, int) and 1 <= self.claim_rounds <= 8):
            raise InputError("claim_rounds", f"must be an integer in 1..8, got {self.claim_rounds!r}")
        if not (isinstance(self.occlusion_samples, int) and 0 <= self.occlusion_samples <= MAX_OCCLUSION_SAMPLES):
            raise InputError("occlusion_samples", f"must be an integer in 0..{MAX_OCCLUSION_SAMPLES}, "
                             f"got {self.occlusion_samples!r}")
        box = self.exposure_box
        if box and not (len(box) == 4 and 0 <= box[0] < box[1] <= self.height and 0 <= box[2] < box[3] <= self.width):
            raise InputError("exposure_box", f"must be (y0, y1, x0, x1) inside the lattice, got {self.exposure_box!r}")
        for name in ("diffusion_window", "adapt_window", "exposure_window"):
            if getattr(self, name) % 2 != 1:
                raise InputError(name, f"window must be odd, got {getattr(self, name)}")


def _source(text):
    """A default's source and meaning from its reference text: ("6.2", "...") or ("ours", "...")."""
    head, _, rest = text.partition(" ")
    if head[:1].isdigit():
        return f"appendix {head}", rest
    return "ours", text.removeprefix("ours: ")


def parameter_tables() -> str:
    """The Markdown tables of docs/model.md: every traced parameter (name, default, unit, range,
    source) and every Static field, made from PAPER_DEFAULTS, UNITS and Static's fields."""
    rows = ["| parameter | default | unit | range | source | meaning |", "|---|---|---|---|---|---|"]
    for name, (default, ref, (lo, hi)) in PAPER_DEFAULTS.items():
        src, meaning = _source(ref)
        hi_s = "never" if hi == NEVER else f"{hi:g}"
        rows.append(f"| `{name}` | {default:g} | {UNITS[name]} | {lo:g} .. {hi_s} | {src} | {meaning} |")
    rows += ["", "| static field | default | meaning (source) |", "|---|---|---|"]
    for f in dataclasses.fields(Static):
        d = "from the arena" if f.default is dataclasses.MISSING else f"`{f.default!r}`"
        rows.append(f"| `{f.name}` | {d} | {f.metadata['doc']} |")
    return "\n".join(rows) + "\n"
