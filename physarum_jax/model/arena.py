"""Arena loading and validation: a greyscale PNG in the project palette plus an optional TOML sidecar.

Palette (grey level of each pixel):
  0-31    habitable (black)
  32-159  wall (dark grey): impassable, never holds an agent
  160-223 obstacle (light grey): see ``obstacle_mode``
  224-255 source (white): each 8-connected white component is one source
The lattice edge acts as a wall.  Every check raises :class:`InputError` naming the
file, the problem and, for pixels, an ``(x, y)`` coordinate (x = column, y = row).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import warnings

from PIL import Image, UnidentifiedImageError
import numpy as np
from scipy import ndimage

from ..errors import InputError
from ..io import read_toml
from ..spec import OPTIONAL, REQUIRED, validate
from .params import check_param_overrides
from .state import window_counts

HABITABLE, WALL, OBSTACLE, SOURCE = 0, 1, 2, 3
OBSTACLE_MODES = ("exposure", "solid")
COVERAGES = ("habitable", "all")
# Our choice, not the paper's: "completely filled" (section 4.1) read as 80 % of the
# coverable cells.  The paper's counts (24,000-70,000) are set per arena in sidecars.
DEFAULT_DENSITY = 0.8
_EIGHT = np.ones((3, 3), bool)


@dataclasses.dataclass(frozen=True)
class Arena:
    """A validated arena; all masks are (H, W) numpy arrays indexed [row=y, col=x]."""

    path: str
    kind: np.ndarray            # (H, W) uint8: HABITABLE / WALL / OBSTACLE / SOURCE
    sources: np.ndarray         # (H, W) int32: 0 = none, k = source k (1-based)
    n_sources: int
    obstacle_mode: str = "exposure"
    coverage: str = "all"
    population: int = 0         # initial agent count
    params: dict = dataclasses.field(default_factory=dict)   # Params overrides
    events: tuple = ()          # validated event dicts, sorted by step
    sidecar: str | None = None
    query: tuple | None = None  # ((x, y) cell per source): point queries, measured from these cells
    scale: float = 1            # lattice px per map cell (a .map drawn at k x k px per cell, or with
                                # 1/n, n x n cells per px); the query cells are map cells, lengths
                                # on the lattice are scale x map
    reference: np.ndarray | None = None   # (H_map, W_map) bool: the map's free cells where the
                                          # lattice is coarser than the map (scale < 1); the
                                          # optimum is measured on them, not on the lattice
    emitter: int = 0            # grow mode: source k (1-based) emits the long-range chemo-attractant
                                # (chemotaxis.py), and the initial blob fills source 1, the
                                # start (state.init_state); 0 = none, the paper's filled blob

    @property
    def shape(self):
        return self.kind.shape

    @property
    def wall(self):
        """Impassable cells: palette walls, plus obstacles in solid mode."""
        w = self.kind == WALL
        if self.obstacle_mode == "solid":
            w = w | (self.kind == OBSTACLE)
        return w

    @property
    def passable(self):
        return ~self.wall

    @property
    def obstacle(self):
        """Obstacle cells that take part in exposure (empty mask in solid mode)."""
        if self.obstacle_mode == "solid":
            return np.zeros(self.shape, bool)
        return self.kind == OBSTACLE

    @property
    def free_space(self):
        """Cells a planned path may use: habitable and source cells (never walls or obstacles)."""
        return (self.kind == HABITABLE) | (self.kind == SOURCE)

    @property
    def measured_space(self):
        """The free cells the optimum is measured on: the map's own (``reference``) where the
        lattice is coarser than the map, else the lattice's free space."""
        return self.free_space if self.reference is None else self.reference

    @property
    def coverable(self):
        """Cells the initial blob is scattered over."""
        if self.coverage == "all":
            return self.passable
        return self.free_space

    def window_room(self, k: int) -> int:
        """The most passable px in any k x k window centred on a passable px (off the lattice
        counts as wall): the most agents the adaptation's window can ever count here.  Where
        this is at most ``removal_max``, no agent is ever removed for crowding, so the blob
        cannot thin (rooms or corridors narrower than the window)."""
        room = window_counts(self.passable, k)
        return int(room[self.passable].max()) if self.passable.any() else 0

    def source_points(self):
        """(S, 2) float64 (x, y) continuous points, one per source: for point queries, in
        query order, the centre of the query cell (on a lattice coarser than the map, where
        the px holding it is not a source px, the centre of the source px nearest it), else
        of the source pixel nearest the component's centroid."""
        if self.query is not None and self.scale >= 1:
            k = self.scale
            return np.array([((x + 0.5) * k, (y + 0.5) * k) for x, y in self.query], float)
        if self.query is not None:   # coarser than the map: the query cell's centre, on the lattice
            # The map's optimum starts there too, so the blob path and the optimum share their
            # ends (a px centre instead was up to 0.35 px off at each end, and a ratio could
            # read 0.994).  Where that px is not a source px (its block holds a blocked cell),
            # the source px nearest it, sought among every source px: labels follow raster
            # order, not the query's (the discs never touch).
            ys, xs = np.nonzero(self.sources > 0)
            pts = []
            for x, y in self.query:
                px, py = (x + 0.5) * self.scale, (y + 0.5) * self.scale
                if self.sources[int(py), int(px)] > 0:
                    pts.append((px, py))
                    continue
                i = np.argmin((xs + 0.5 - px) ** 2 + (ys + 0.5 - py) ** 2)
                pts.append((xs[i] + 0.5, ys[i] + 0.5))
            return np.array(pts, float)
        pts = []
        for k in range(1, self.n_sources + 1):
            ys, xs = np.nonzero(self.sources == k)
            cy, cx = ys.mean(), xs.mean()
            i = np.argmin((ys - cy) ** 2 + (xs - cx) ** 2)
            pts.append((xs[i] + 0.5, ys[i] + 0.5))
        return np.array(pts, float)


def classify(grey: np.ndarray) -> np.ndarray:
    kind = np.full(grey.shape, HABITABLE, np.uint8)
    kind[(grey >= 32) & (grey <= 159)] = WALL
    kind[(grey >= 160) & (grey <= 223)] = OBSTACLE
    kind[grey >= 224] = SOURCE
    return kind


def _xy(rc):
    return f"pixel (x={int(rc[1])}, y={int(rc[0])})"


MAX_PIXELS = 16_000_000   # ours: the largest arena read (4000 x 4000), checked from the header


def read_grey(path: Path) -> np.ndarray:
    """Read a PNG as (H, W) uint8 grey levels; non-grey or transparent pixels, other formats
    named .png, and images over MAX_PIXELS are errors."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                if im.format != "PNG":
                    raise InputError(path, f"is a {im.format} image, not a PNG (grey levels must be exact)")
                if im.width * im.height > MAX_PIXELS:
                    raise InputError(path, f"image of {im.width}x{im.height} px exceeds the limit of "
                                     f"{MAX_PIXELS:,} px")
                im.load()
                mode = im.mode
                if mode in ("L", "1"):
                    return np.asarray(im.convert("L"))
                if mode in ("I;16", "I", "F"):
                    raise InputError(path, f"image mode {mode} is not 8-bit greyscale; save as 8-bit grey or RGB")
                rgba = np.asarray(im.convert("RGBA"))
    except (OSError, UnidentifiedImageError, ValueError, Image.DecompressionBombWarning,
            Image.DecompressionBombError) as e:
        if isinstance(e, InputError):
            raise
        raise InputError(path, f"cannot read image ({e.__class__.__name__}: {e})") from None
    alpha = rgba[..., 3]
    bad = np.argwhere(alpha != 255)
    if len(bad):
        raise InputError(path, f"transparent pixel (alpha {alpha[tuple(bad[0])]}); arenas must be opaque", _xy(bad[0]))
    r, g, b = rgba[..., 0], rgba[..., 1], rgba[..., 2]
    bad = np.argwhere((r != g) | (g != b))
    if len(bad):
        y, x = bad[0]
        raise InputError(path, f"non-grey colour RGB{tuple(int(c) for c in rgba[y, x, :3])} "
                         f"({len(bad)} such pixels); the palette is greyscale", _xy(bad[0]))
    return r.copy()


# Sidecar schemas (spec.validate): every key optional here; ranges are checked where the value is used.
_ARENA_SCHEMA = {k: (kind, None, None, OPTIONAL) for k, kind in
                 (("obstacle_mode", "str"), ("coverage", "str"), ("population", "int"), ("density", "float"),
                  ("sources", "list"))}
_EVENT_SCHEMA = {"step": ("int", None, None, REQUIRED), "remove_sources": ("list", None, None, OPTIONAL),
                 "wall_repellent": ("float", None, None, OPTIONAL),
                 "obstacle_repellent": ("float", None, None, OPTIONAL)}


def load_sidecar(path: Path) -> dict:
    data = read_toml(path, "sidecar")
    unknown = set(data) - {"arena", "params", "events"}
    if unknown:
        raise InputError(path, f"unknown section or key {sorted(unknown)[0]!r}; "
                         "allowed: [arena], [params], [[events]]")
    for key, what in (("arena", "a table [arena]"), ("params", "a table [params]")):
        if key in data and not isinstance(data[key], dict):
            raise InputError(path, f"{key} must be {what}, got {type(data[key]).__name__} {data[key]!r}", key)
    if "events" in data and not (isinstance(data["events"], list) and all(isinstance(e, dict) for e in data["events"])):
        raise InputError(path, "events must be an array of tables [[events]]", "events")
    return data


def load_arena(path, sidecar=None, *, obstacle_mode=None, coverage=None, population=None, density=None) -> Arena:
    """Load and validate an arena PNG and its sidecar (``<stem>.toml`` beside it, if present).

    Keyword arguments override the sidecar (as the CLI flags do)."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    grey = read_grey(path)
    if grey.ndim != 2 or min(grey.shape) < 3:
        raise InputError(path, f"image is {grey.shape}, need at least 3x3 pixels")
    kind = classify(grey)

    side = Path(sidecar) if sidecar else path.with_suffix(".toml")
    data = load_sidecar(side) if side.exists() else {}
    if sidecar and not side.exists():
        raise InputError(side, "no such sidecar file")
    sec = validate(side, data.get("arena", {}), _ARENA_SCHEMA, "[arena].")

    mode = obstacle_mode or sec.get("obstacle_mode", "exposure")
    if mode not in OBSTACLE_MODES:
        raise InputError(side if not obstacle_mode else "--obstacle-mode",
                         f"obstacle_mode {mode!r} is not one of {OBSTACLE_MODES}", "[arena].obstacle_mode")
    cov = coverage or sec.get("coverage", "all" if mode == "exposure" else "habitable")
    if cov not in COVERAGES:
        raise InputError(side if not coverage else "--coverage",
                         f"coverage {cov!r} is not one of {COVERAGES}", "[arena].coverage")

    if not (kind == HABITABLE).any():
        raise InputError(path, "no habitable (black, grey 0-31) pixel")
    labels, n = ndimage.label(kind == SOURCE, structure=_EIGHT)
    if n == 0:
        raise InputError(path, "no source (white, grey 224-255) pixel")
    near = ndimage.binary_dilation(kind == HABITABLE, structure=_EIGHT)
    for k in range(1, n + 1):
        comp = labels == k
        if not (comp & near).any():
            raise InputError(path, f"source {k} has no habitable neighbour", _xy(np.argwhere(comp)[0]))

    labels = _number_sources(side, labels, n, sec.get("sources"))

    arena = Arena(str(path), kind, labels.astype(np.int32), n, mode, cov, 0, {}, (), str(side) if data else None)
    n_cells = int(arena.coverable.sum())
    if population is not None and density is not None:
        raise InputError("arguments", "give a population count or a density, not both")
    if population is None and density is None:
        population, density = sec.get("population"), sec.get("density")
        where, src = "[arena]", side
        if population is not None and density is not None:
            raise InputError(side, "set population or density, not both", "[arena]")
    else:
        where, src = "", "--population/--density"
    if population is None:
        density = DEFAULT_DENSITY if density is None else density
        if not 0 < density <= 1:
            raise InputError(src, f"density {density} out of range (0, 1]", where + ".density")
        population = max(1, int(round(density * n_cells)))
    if not 1 <= population <= n_cells:
        raise InputError(src, f"population {population} out of range 1..{n_cells} (coverable cells)",
                         where + ".population")

    params = dict(data.get("params", {}))
    check_param_overrides(side, params)
    events = _check_events(side, data.get("events", []), n)
    return dataclasses.replace(arena, population=int(population), params=params, events=events)


def _number_sources(side, labels, n, points):
    """Renumber components so source k contains the k-th sidecar point (default: raster order)."""
    if points is None:
        return labels
    if len(points) != n:
        raise InputError(side, f"[arena].sources lists {len(points)} points but the image has {n} sources")
    out = np.zeros_like(labels)
    seen = set()
    for k, p in enumerate(points, 1):
        ok = isinstance(p, list) and len(p) == 2 and all(isinstance(c, int) and not isinstance(c, bool) for c in p)
        if not ok:
            raise InputError(side, f"source point {p!r} is not [x, y] integers", f"[arena].sources[{k - 1}]")
        x, y = p
        if not (0 <= y < labels.shape[0] and 0 <= x < labels.shape[1]) or labels[y, x] == 0:
            raise InputError(side, f"point (x={x}, y={y}) is not on a source pixel", f"[arena].sources[{k - 1}]")
        if labels[y, x] in seen:
            raise InputError(side, f"point (x={x}, y={y}) names a source already numbered", f"[arena].sources[{k - 1}]")
        seen.add(labels[y, x])
        out[labels == labels[y, x]] = k
    return out


def _check_events(side, events, n_sources):
    out = []
    if not isinstance(events, list):
        raise InputError(side, "events must be an array of tables [[events]]")
    for i, ev in enumerate(events):
        where = f"[[events]] #{i + 1}"
        ev = validate(side, ev, _EVENT_SCHEMA, f"{where}.")
        if ev["step"] < 0:
            raise InputError(side, f"step {ev['step']} is negative", where)
        if len(ev) == 1:
            raise InputError(
                side, "event does nothing (give remove_sources, wall_repellent or obstacle_repellent)", where
            )
        if "remove_sources" in ev and not ev["remove_sources"]:
            raise InputError(side, "remove_sources is empty", where)
        for k in ev.get("remove_sources", []):
            if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= n_sources:
                raise InputError(side, f"remove_sources names {k!r}; sources are 1..{n_sources}", where)
        for key in ("wall_repellent", "obstacle_repellent"):
            if key in ev and not (math.isfinite(ev[key]) and 0 <= ev[key] <= 1e6):
                raise InputError(side, f"{key} factor {ev[key]} must be in [0, 1e6]", where)
        if ev["step"] > 2**31 - 2:
            raise InputError(side, f"step {ev['step']} is beyond the int32 step counter", where)
        out.append(dict(ev))
    return tuple(sorted(out, key=lambda e: e["step"]))


def wall_islands_as_obstacles(arena: Arena) -> Arena:
    """``arena`` with its wall islands (wall px not 8-joined to a wall px on the lattice edge)
    as exposure obstacles (Fig. 7's mechanism: repellent once the blob uncovers them), in
    exposure mode; what ``plan --islands exposure`` makes of a PNG arena."""
    from .state import border_walls
    wall = arena.kind == WALL
    kind = arena.kind.copy()
    kind[wall & ~border_walls(wall)] = OBSTACLE
    return dataclasses.replace(arena, kind=kind, obstacle_mode="exposure")


def arena_from_masks(kind: np.ndarray, name="<array>", **kw) -> Arena:
    """Build an arena from a kind-code array (used by the Moving AI import and by tests)."""
    labels, n = ndimage.label(kind == SOURCE, structure=_EIGHT)
    mode = kw.pop("obstacle_mode", "exposure")
    cov = kw.pop("coverage", "all" if mode == "exposure" else "habitable")
    arena = Arena(name, kind.astype(np.uint8), labels.astype(np.int32), n, mode, cov)
    pop, density = kw.pop("population", None), kw.pop("density", None)
    n_cells = int(arena.coverable.sum())
    if pop is not None and density is not None:
        raise InputError("--population/--density", "give a population count or a density, not both")
    if pop is None:
        density = DEFAULT_DENSITY if density is None else density
        if not 0 < density <= 1:
            raise InputError("--density", f"density {density} out of range (0, 1] for {name}")
        pop = max(1, int(round(density * n_cells)))
    if not 1 <= pop <= n_cells:
        raise InputError("--population", f"population {pop} out of range 1..{n_cells} (coverable cells of {name})")
    return dataclasses.replace(arena, population=int(pop), **kw)
