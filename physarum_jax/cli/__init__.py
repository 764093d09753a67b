"""The command line, ``physarum-jax``."""
from .._exports import lazy_exports

_NAMES = {
    "build_parser": "main", "host_devices": "main",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
