"""Moving AI benchmark import: ``.map`` grids to arenas and ``.scen`` rows to source pairs."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.morphology import skeletonize

from ..errors import InputError
from ..model.arena import HABITABLE, MAX_PIXELS, OBSTACLE, SOURCE, WALL, arena_from_masks
from ..model.state import border_walls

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


SOURCE_RADIUS = 3   # ours: px radius of the source disc of a point query (docs/cli.md, *plan*)
# Ours, chosen on the planner's training set (docs/design-notes.md): ``--scale auto`` draws a map at
# the least k with k * corridor_width(map) >= AUTO_SCALE_WIDTH lattice px, at most AUTO_SCALE_MAX
# (scale 3 found no more paths than 2 on the training maps it would be chosen for, at 2.25x the cost).
AUTO_SCALE_WIDTH = 20.0
AUTO_SCALE_MAX = 2
# Ours, chosen on the planner's training set (docs/design-notes.md, *Shrink mode: the chosen values*):
# a map where at least AUTO_COARSEN_SHARE of the free space lies in discs AUTO_COARSEN_WIDTH px across once n x n
# cells become one px (open_fraction) is drawn at 1/n, n at most AUTO_COARSEN_MAX: there the
# shrinking blob crosses the map in 1/n of the steps with 1/n^2 of the agents, and wall islands
# can be exposure obstacles.  (The same rule on corridor_width, the skeleton's median, cannot
# tell an old town's open ground between narrow gaps from a network of narrow corridors: both
# measured 20-30 cells on the training maps, and only the first gains at 1/2.)
AUTO_COARSEN_WIDTH = 20.0
AUTO_COARSEN_SHARE = 0.5
AUTO_COARSEN_MAX = 2


def corridor_width(free) -> float:
    """Typical corridor width of a map, in cells: twice the median distance from the medial
    axis (skeleton) of the free space to the nearest blocked cell or the map's edge."""
    d = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    sk = skeletonize(free)
    return float(2 * np.median(d[sk])) if sk.any() else 0.0


def open_fraction(free, width) -> float:
    """The share of the free cells that lie in a disc ``width`` cells across inside the free
    space (the opening of the free space by that disc; a disc fits where the distance to the
    nearest blocked cell or the map's edge is >= width / 2).  Weighted by area, unlike
    :func:`corridor_width`: the share of the map where the blob is wide, not its narrow gaps."""
    free = np.asarray(free, bool)
    d = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    centres = d >= width / 2
    if not centres.any():
        return 0.0
    covered = ndimage.distance_transform_edt(~centres) < width / 2
    return float((covered & free).sum() / free.sum())


def auto_scale(free):
    """The lattice scale ``--scale auto`` chooses for a map: 1/n (a float) for the largest n <=
    AUTO_COARSEN_MAX with open_fraction(free, n * AUTO_COARSEN_WIDTH) >= AUTO_COARSEN_SHARE,
    else the least integer k <= AUTO_SCALE_MAX with k * corridor_width >= AUTO_SCALE_WIDTH."""
    for n in range(AUTO_COARSEN_MAX, 1, -1):
        if open_fraction(free, n * AUTO_COARSEN_WIDTH) >= AUTO_COARSEN_SHARE:
            return 1 / n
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


# "auto" (the planner preset's; docs/design-notes.md, *Shrink mode: the chosen values*): exposure obstacles
# on a map drawn coarser than its cells, where Fig. 7's shrinking sheet gave the shorter paths,
# wall otherwise, where exposure lost paths round pillars on the training maps.
ISLANDS = ("wall", "exposure", "auto")


MAX_REFINE = 8    # the finest lattice scale: 8 x 8 px per map cell
MAX_COARSEN = 4   # the coarsest lattice scale: one px per 4 x 4 map cells


def parse_scale(text, flag="--scale"):
    """``auto``, an integer k in 1..MAX_REFINE (k x k lattice px per map cell) or ``1/n`` with n in
    2..MAX_COARSEN (n x n map cells per px); anything else is one InputError naming ``flag``."""
    t = str(text).strip()
    if t == "auto":
        return t
    if t.isdigit() and 1 <= int(t) <= MAX_REFINE:
        return int(t)
    num, _, den = t.partition("/")
    if num == "1" and den.isdigit() and 2 <= int(den) <= MAX_COARSEN:
        return 1 / int(den)
    raise InputError(flag, f"must be auto, 1..{MAX_REFINE} lattice px per map cell, or 1/n with n in "
                           f"2..{MAX_COARSEN} map cells per px, got {text!r}")


def coarsen(free, n):
    """(ceil(H/n), ceil(W/n)) bool: a px is free iff all n x n map cells under it are free (cells
    beyond the map count as blocked), so walls never vanish; narrow passages may close."""
    h, w = -(-free.shape[0] // n), -(-free.shape[1] // n)
    pad = np.zeros((h * n, w * n), bool)
    pad[:free.shape[0], :free.shape[1]] = free
    return pad.reshape(h, n, w, n).all((1, 3))


def _coarse_cell(fine, x, y, n):
    """The free px of the coarse lattice ``fine`` nearest query cell (x, y)'s centre, among the
    px over that cell and their 8 neighbours; None if none is free."""
    px, py = (x + 0.5) / n, (y + 0.5) / n
    best = None
    for cy in range(int(py) - 1, int(py) + 2):
        for cx in range(int(px) - 1, int(px) + 2):
            if 0 <= cy < fine.shape[0] and 0 <= cx < fine.shape[1] and fine[cy, cx]:
                d = (cx + 0.5 - px) ** 2 + (cy + 0.5 - py) ** 2
                if best is None or d < best[0]:
                    best = (d, cx, cy)
    return None if best is None else best[1:]


def thick_islands(islands, min_width):
    """(H, W) bool: the 8-connected components of ``islands`` at least ``min_width`` px thick
    (twice the largest Euclidean distance from one of its px to a px outside it)."""
    if min_width <= 0 or not islands.any():
        return islands
    lab, n = ndimage.label(islands, structure=np.ones((3, 3), bool))
    depth = ndimage.maximum(ndimage.distance_transform_edt(islands), lab, np.arange(1, n + 1))
    keep = np.concatenate([[False], 2 * np.asarray(depth) >= min_width])
    return keep[lab]


def map_arena(path, start=None, goal=None, source_radius=SOURCE_RADIUS, free=None, scale=1, islands="wall",
              exposure_min_width=0.0, **kw):
    """An arena from a ``.map``: blocked cells become wall; the ``start``/``goal`` cells become
    source discs of radius ``source_radius`` lattice px (:func:`query_disc`), and the path is
    measured from the query cells themselves (``Arena.query``).  ``scale`` k draws each map
    cell as k x k lattice px (the query disc centred on the middle px of its cell), so that a
    map with corridors a few cells wide gives the model's 9x9 windows room to act; ``scale``
    1/n draws n x n map cells as one px (:func:`coarsen`), so that a large map with wide
    corridors is drawn at the size of the paper's arenas, and the optimum is still measured
    on the map itself (``Arena.reference``).
    ``islands="exposure"``: blocked cells not 8-joined to the map's border become exposure
    obstacles (Fig. 7's mechanism: covered at first, repellent once the blob uncovers them;
    never free space for the path or the optimum), the rest stay wall; ``"auto"``: exposure
    at a scale 1/n, else wall (ISLANDS).  ``exposure_min_width`` (lattice px): islands thinner
    than this (twice their largest inscribed radius) stay wall even then, since a band lying on
    an island less than an uncover window wide never uncovers it (:func:`thick_islands`)."""
    free = read_map(path) if free is None else free
    coarse = isinstance(scale, float) and round(1 / scale) in range(2, MAX_COARSEN + 1) \
        and math.isclose(scale * round(1 / scale), 1.0)
    if not (coarse or (isinstance(scale, int) and 1 <= scale <= MAX_REFINE)):
        raise InputError(path, f"lattice scale must be an integer in 1..{MAX_REFINE} or 1/n with n in "
                               f"2..{MAX_COARSEN}, got {scale!r}")
    if islands not in ISLANDS:
        raise InputError(path, f"islands must be one of {ISLANDS}, got {islands!r}")
    n = round(1 / scale) if coarse else 1
    if islands == "auto":
        islands = "exposure" if coarse else "wall"
    if coarse:
        fine = coarsen(free, n)
    else:
        fine = np.kron(free, np.ones((scale, scale), bool)) if scale > 1 else free
    kind = np.where(fine, HABITABLE, WALL).astype(np.uint8)
    if islands == "exposure":
        kind[thick_islands(~fine & ~border_walls(~fine), exposure_min_width)] = OBSTACLE
    discs = []
    for name, p in (("start", start), ("goal", goal)):
        if p is None:
            continue
        x, y = p
        if not (0 <= y < free.shape[0] and 0 <= x < free.shape[1]):
            raise InputError(path, f"{name} (x={x}, y={y}) is off the map ({free.shape[1]}x{free.shape[0]})")
        if not free[y, x]:
            raise InputError(path, f"{name} (x={x}, y={y}) is a blocked cell")
        if coarse:
            c = _coarse_cell(fine, x, y, n)
            if c is None:
                raise InputError(path, f"{name} (x={x}, y={y}) has no free px near it at lattice scale 1/{n} "
                                       f"(every {n}x{n} block round it holds a blocked cell); use a larger scale")
        else:
            c = (x * scale + scale // 2, y * scale + scale // 2)
        d = query_disc(fine, c, source_radius)
        if not ndimage.binary_dilation(d, np.ones((3, 3), bool))[fine & ~d].any():
            raise InputError(path, f"{name} (x={x}, y={y}) has no free cell around its source")
        discs.append(d)
    if len(discs) == 2 and (ndimage.binary_dilation(discs[0], np.ones((3, 3), bool)) & discs[1]).any():
        raise InputError(path, f"start {tuple(start)} and goal {tuple(goal)} are too close: their source discs "
                               f"(radius {source_radius}) touch and would merge into one source")
    if coarse and len(discs) == 2:
        lab, _ = ndimage.label(fine)
        if lab[discs[0]].max() != lab[discs[1]].max():
            raise InputError(path, f"at lattice scale 1/{n} start {tuple(start)} and goal {tuple(goal)} are not "
                                   f"connected: a passage narrower than {n} cells closes; use a larger scale")
    for d in discs:
        kind[d] = SOURCE
    query = (tuple(start), tuple(goal)) if len(discs) == 2 else None
    return dataclasses.replace(arena_from_masks(kind, str(path), **kw), query=query, scale=scale,
                               reference=free.copy() if coarse else None)
