"""The model: Jones's agents on a diffusive lattice, the step and its stages (project stimuli,
motor stage, sensory stage, diffuse, adapt the population), its parameters and its state."""

from .._exports import lazy_exports

_NAMES = {
    "Model": "step",
    "make_step": "step",
    "State": "state",
    "Agents": "state",
    "Geometry": "state",
    "init_state": "state",
    "Params": "params",
    "Static": "params",
    "make_params": "params",
    "params_to_dict": "params",
    "PAPER_DEFAULTS": "params",
    "Arena": "arena",
    "load_arena": "arena",
    "arena_from_masks": "arena",
    "project": "field",
    "deposit": "field",
    "diffuse": "field",
    "motor_stage": "motion",
    "sensory_stage": "sensing",
    "adapt_stage": "population",
    "log_field": "chemotaxis",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
