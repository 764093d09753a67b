"""The run machinery: vmapped, sharded batches in compiled chunks, checkpoints that resume,
the store of compiled programs, manifests, pictures, and Jones's sequential engine."""

from .._exports import lazy_exports

_NAMES = {
    "run_batch": "batch",
    "BatchResult": "batch",
    "save_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "make_manifest": "manifest",
    "environment": "manifest",
    "SequentialModel": "reference",
    "run_sequential": "reference",
}
__all__ = list(_NAMES)
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)
