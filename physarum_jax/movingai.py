"""Moving AI benchmark import: ``.map`` grids to arenas and ``.scen`` rows to source pairs."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .arena import HABITABLE, SOURCE, WALL, arena_from_masks
from .errors import InputError

PASSABLE = set(".GS")
BLOCKED = set("@OTW")


def read_map(path) -> np.ndarray:
    """(H, W) bool free mask of a Moving AI ``.map`` (``.``, ``G``, ``S`` free; ``@ O T W`` blocked)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read map ({e})") from None
    head = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            head[parts[0]] = parts[1]
        i += 1
    try:
        h, w = int(head["height"]), int(head["width"])
    except (KeyError, ValueError):
        raise InputError(path, "header lacks 'height N' / 'width N' before the 'map' line") from None
    rows = [ln.rstrip("\r\n") for ln in lines[i + 1:i + 1 + h]]
    if len(rows) != h:
        raise InputError(path, f"header says height {h} but {len(rows)} grid rows follow")
    free = np.zeros((h, w), bool)
    for y, row in enumerate(rows):
        if len(row) < w:
            raise InputError(path, f"row {y} has {len(row)} characters, expected {w}", f"line {i + 2 + y}")
        for x, ch in enumerate(row[:w]):
            if ch in PASSABLE:
                free[y, x] = True
            elif ch not in BLOCKED:
                raise InputError(path, f"unknown terrain character {ch!r}", f"(x={x}, y={y})")
    return free


@dataclasses.dataclass(frozen=True)
class Scenario:
    bucket: int
    start: tuple      # (x, y) cell
    goal: tuple
    optimal: float    # octile optimum from the file


def read_scen(path) -> list[Scenario]:
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read scenario file ({e})") from None
    out = []
    for n, ln in enumerate(lines, 1):
        if not ln.strip() or ln.startswith("version"):
            continue
        f = ln.split("\t") if "\t" in ln else ln.split()
        try:
            out.append(Scenario(int(f[0]), (int(f[4]), int(f[5])), (int(f[6]), int(f[7])), float(f[8])))
        except (IndexError, ValueError):
            raise InputError(path, "expected 'bucket map width height sx sy gx gy length'", f"line {n}") from None
    return out


def map_arena(path, start=None, goal=None, **kw):
    """An arena from a ``.map``: blocked cells become wall; ``start``/``goal`` cells become sources."""
    free = read_map(path)
    kind = np.where(free, HABITABLE, WALL).astype(np.uint8)
    for name, p in (("start", start), ("goal", goal)):
        if p is None:
            continue
        x, y = p
        if not (0 <= y < free.shape[0] and 0 <= x < free.shape[1]) or not free[y, x]:
            raise InputError(path, f"{name} (x={x}, y={y}) is not a free cell of the map")
        kind[y, x] = SOURCE
    return arena_from_masks(kind, str(path), **kw)
