"""Statistics: the blob read as a path or a network, path length against the geodesic optimum,
and the same reading inside jit."""

from .._exports import lazy_exports

_NAMES = {
    "ArenaOptimum": "metrics",
    "frame_summary": "metrics",
    "path_metrics": "metrics",
    "network_metrics": "metrics",
    "series_metrics": "metrics",
    "Geodesic": "geodesic",
    "octile_length": "octile",
    "make_headline": "native",
    "seed_metrics": "report",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
