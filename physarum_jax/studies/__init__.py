"""Studies: parameter sweeps, seed-to-seed variability, tuning, the paper's figures, results
as DataFrames, and the throughput benchmark."""

from .._exports import lazy_exports

_NAMES = {
    "run_sweep": "sweep",
    "read_results": "sweep",
    "seed_study": "variability",
    "t_interval": "variability",
    "bootstrap_ci": "variability",
    "seeds_needed": "variability",
    "Tuner": "tune",
    "load_tune_spec": "tune",
    "compare": "tune_record",
    "make_objective": "objective",
    "run_figure": "reproduce",
    "load": "results",
    "load_series": "results",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
