"""Moving AI benchmark import: ``.map`` grids to arenas and ``.scen`` rows to source pairs."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.morphology import skeletonize

from .arena import HABITABLE, MAX_PIXELS, OBSTACLE, SOURCE, WALL, arena_from_masks
from .errors import InputError
from .state import border_walls

PASSABLE = set(".GS")
BLOCKED = set("@OTW")


def parse_xy(text, flag):
    """``"X,Y"`` as two finite floats; anything else is one InputError naming ``flag``."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(flag, f"expected X,Y, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > 2 ** 31 - 1:
        raise InputError(flag, f"expected finite X,Y within the 32-bit range, got {text!r}")
    return x, y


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
    if h < 1 or w < 1 or h * w > MAX_PIXELS:
        raise InputError(path, f"header size {w}x{h} is not between 1x1 and {MAX_PIXELS:,} cells")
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


SOURCE_RADIUS = 3   # ours: px radius of the source disc of a point query (README, Model notes)
# Ours, chosen on the planner's training set (README, Planner): ``--scale auto`` draws a map at
# the least k with k * corridor_width(map) >= AUTO_SCALE_WIDTH lattice px, at most AUTO_SCALE_MAX
# (scale 3 found no more paths than 2 on the training maps it would be chosen for, at 2.25x the cost).
AUTO_SCALE_WIDTH = 20.0
AUTO_SCALE_MAX = 2


def corridor_width(free) -> float:
    """Typical corridor width of a map, in cells: twice the median distance from the medial
    axis (skeleton) of the free space to the nearest blocked cell or the map's edge."""
    d = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    sk = skeletonize(free)
    return float(2 * np.median(d[sk])) if sk.any() else 0.0


def auto_scale(free) -> int:
    """The lattice scale ``--scale auto`` chooses for a map (see AUTO_SCALE_WIDTH)."""
    w = corridor_width(free)
    k = int(np.ceil(AUTO_SCALE_WIDTH / w)) if w > 0 else AUTO_SCALE_MAX
    return max(1, min(AUTO_SCALE_MAX, k))


def query_disc(free, cell, radius):
    """(H, W) bool: the free cells within ``radius`` (Euclidean, cell centres) of ``cell`` that
    are 4-connected to it inside the disc, so a disc never reaches through a thin wall."""
    x, y = cell
    h, w = free.shape
    yy, xx = np.ogrid[:h, :w]
    disc = free & ((xx - x) ** 2 + (yy - y) ** 2 <= radius * radius)
    lab, _ = ndimage.label(disc)
    return lab == lab[y, x]


ISLANDS = ("wall", "exposure")


def map_arena(path, start=None, goal=None, source_radius=SOURCE_RADIUS, free=None, scale=1, islands="wall", **kw):
    """An arena from a ``.map``: blocked cells become wall; the ``start``/``goal`` cells become
    source discs of radius ``source_radius`` lattice px (:func:`query_disc`), and the path is
    measured from the query cells themselves (``Arena.query``).  ``scale`` k draws each map
    cell as k x k lattice px (the query disc centred on the middle px of its cell), so that a
    map with corridors a few cells wide gives the model's 9x9 windows room to act.
    ``islands="exposure"``: blocked cells not 8-joined to the map's border become exposure
    obstacles (Fig. 7's mechanism: covered at first, repellent once the blob uncovers them;
    never free space for the path or the optimum), the rest stay wall."""
    free = read_map(path) if free is None else free
    if not (isinstance(scale, int) and 1 <= scale <= 8):
        raise InputError(path, f"lattice scale must be an integer in 1..8, got {scale!r}")
    if islands not in ISLANDS:
        raise InputError(path, f"islands must be one of {ISLANDS}, got {islands!r}")
    fine = np.kron(free, np.ones((scale, scale), bool)) if scale > 1 else free
    kind = np.where(fine, HABITABLE, WALL).astype(np.uint8)
    if islands == "exposure":
        kind[~fine & ~border_walls(~fine)] = OBSTACLE
    discs = []
    for name, p in (("start", start), ("goal", goal)):
        if p is None:
            continue
        x, y = p
        if not (0 <= y < free.shape[0] and 0 <= x < free.shape[1]):
            raise InputError(path, f"{name} (x={x}, y={y}) is off the map ({free.shape[1]}x{free.shape[0]})")
        if not free[y, x]:
            raise InputError(path, f"{name} (x={x}, y={y}) is a blocked cell")
        d = query_disc(fine, (x * scale + scale // 2, y * scale + scale // 2), source_radius)
        if not ndimage.binary_dilation(d, np.ones((3, 3), bool))[fine & ~d].any():
            raise InputError(path, f"{name} (x={x}, y={y}) has no free cell around its source")
        discs.append(d)
    if len(discs) == 2 and (ndimage.binary_dilation(discs[0], np.ones((3, 3), bool)) & discs[1]).any():
        raise InputError(path, f"start {tuple(start)} and goal {tuple(goal)} are too close: their source discs "
                               f"(radius {source_radius}) touch and would merge into one source")
    for d in discs:
        kind[d] = SOURCE
    query = (tuple(start), tuple(goal)) if len(discs) == 2 else None
    return dataclasses.replace(arena_from_masks(kind, str(path), **kw), query=query, scale=scale)
