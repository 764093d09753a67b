"""The planner: point queries on maps as one batch, its presets and modes, Moving AI maps and
the generator of training arenas."""

from .._exports import lazy_exports

_NAMES = {
    "PRESETS": "plan",
    "PlanConfig": "plan",
    "resolve": "plan",
    "Query": "plan",
    "Convergence": "plan",
    "sample_scenarios": "plan",
    "query_arenas": "plan",
    "grow_arenas": "plan",
    "run_plans": "plan",
    "summarise": "plan",
    "read_map": "movingai",
    "read_scen": "movingai",
    "map_arena": "movingai",
    "auto_scale": "movingai",
    "generated_arena": "generate",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
