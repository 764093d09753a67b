"""physarum-jax: Jones's multi-agent Physarum model in JAX, for batch studies of path planning.

The public names, by subpackage: ``model`` (the step and its stages), ``runs`` (batches,
checkpoints, the program store), ``stats`` (path metrics against the geodesic optimum),
``flow`` (Tero's adaptive tube network, the second model), ``planner`` (point queries on maps)
and ``studies`` (sweeps, tuning, the paper's figures).
"""
from ._exports import lazy_exports

_NAMES = {
    "Model": "model", "Params": "model", "Static": "model", "State": "model", "make_params": "model",
    "load_arena": "model", "run_batch": "runs", "ArenaOptimum": "stats", "path_metrics": "stats",
    "FlowModel": "flow", "run_flow": "flow", "resolve": "planner", "run_plans": "planner", "run_sweep": "studies",
    "load": "studies", "load_series": "studies", "InputError": "errors",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
