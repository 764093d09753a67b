"""Small arenas shared by the test suite, the notebooks' smoke mode and the experiments
(after ``jumanji.testing``): the library's own fixtures, so nothing imports from ``tests``
or ``experiments``."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from .arena import HABITABLE, SOURCE, WALL

# Grey levels of the PNG palette (arena.classify): habitable, wall, source.
GREY_HABITABLE, GREY_WALL, GREY_SOURCE = 0, 100, 255


def small_kind(h=40, w=56, pillar=True) -> np.ndarray:
    """(h, w) kind codes: a walled room, optionally a wall pillar between two 3x3 sources."""
    k = np.full((h, w), WALL, np.uint8)
    k[3:h - 3, 3:w - 3] = HABITABLE
    if pillar:
        k[h // 3:h - 3, w // 2 - 2:w // 2 + 2] = WALL
    k[h // 2 - 1:h // 2 + 2, 6:9] = SOURCE
    k[h // 2 - 1:h // 2 + 2, w - 9:w - 6] = SOURCE
    return k


def tiny_room(folder, population=600, name="tiny") -> Path:
    """Write a 44x30 two-source room PNG with its sidecar into ``folder``; returns the PNG."""
    folder = Path(folder)
    g = np.full((30, 44), GREY_WALL, np.uint8)
    g[2:-2, 2:-2] = GREY_HABITABLE
    g[14:16, 5:7] = GREY_SOURCE
    g[14:16, 37:39] = GREY_SOURCE
    Image.fromarray(g).save(folder / f"{name}.png")
    (folder / f"{name}.toml").write_text(f"[arena]\npopulation = {population}\n")
    return folder / f"{name}.png"
