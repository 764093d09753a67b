"""Shared set-up for the notebooks: a smoke switch (PHYSARUM_SMOKE=1) that shrinks arenas and steps."""
import os
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

SMOKE = os.environ.get("PHYSARUM_SMOKE") == "1"
ROOT = Path(__file__).resolve().parent.parent


def arena_path():
    """The Fig. 1 arena, or in smoke mode a tiny two-source room written to a temp folder."""
    if not SMOKE:
        return ROOT / "arenas" / "fig1.png"
    d = Path(tempfile.mkdtemp())
    g = np.full((30, 44), 100, np.uint8)
    g[2:-2, 2:-2] = 0
    g[14:16, 5:7] = 255
    g[14:16, 37:39] = 255
    Image.fromarray(g).save(d / "tiny.png")
    (d / "tiny.toml").write_text("[arena]\npopulation = 600\n")
    return d / "tiny.png"
