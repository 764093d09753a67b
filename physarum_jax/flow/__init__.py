"""Tero's adaptive flow network (Tero, Kobayashi & Nakagaki 2007) beside Jones's agents: the
graph of a map's free cells, Kirchhoff's law, the adaptation of the tubes, and its readout."""

from .._exports import lazy_exports

_NAMES = {
    "Graph": "graph",
    "build_graph": "graph",
    "FlowModel": "network",
    "FlowParams": "network",
    "FlowStatic": "network",
    "FlowState": "network",
    "FLOW_DEFAULTS": "network",
    "make_flow_params": "network",
    "reading": "readout",
    "follow_flux": "readout",
    "run_flow": "run",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
