"""Shared set-up for the notebooks: a smoke switch (PHYSARUM_SMOKE=1) that shrinks arenas and steps."""
import os
from pathlib import Path
import tempfile

SMOKE = os.environ.get("PHYSARUM_SMOKE") == "1"
ROOT = Path(__file__).resolve().parent.parent


def arena_path():
    """The Fig. 1 arena, or in smoke mode a tiny two-source room written to a temp folder."""
    if not SMOKE:
        return ROOT / "arenas" / "fig1.png"
    from physarum_jax.testing import tiny_room
    return tiny_room(tempfile.mkdtemp())
