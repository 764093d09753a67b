"""Path metrics of a blob against the geodesic optimum (host side).

All lengths are Euclidean (any-angle) px between the sources' representative points
(``Arena.source_points``); the blob path is the shortest path constrained to the blob mask
(see blob.py), the optimum the shortest path in the arena's free space.  The blob mask is a
subset of free space, so ``length_ratio >= 1`` up to the geodesic's numerical error.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial.distance import directed_hausdorff

from . import optimum_store
from .blob import band_width, blob_mask, components, loops, skeleton_length, source_components
from .geodesic import Geodesic
from .octile import octile_length, octile_path, reference_octile
from .thresholds import BRANCH_MIN_AREA, CONVERGED_TOL, MAX_COVER, MAX_SPREAD, SINGLE_PATH_RADIUS, THIN_WIDTH


class ArenaOptimum:
    """Geodesic optimum and clearance map of one arena, computed once and reused."""

    def __init__(self, arena, geo=None):
        """``geo``: a Geodesic of this arena's free space to share (plan's queries on one
        map share one visibility graph); built here if not given."""
        self.arena = arena
        self.points = arena.source_points()
        # A map drawn coarser than its cells (scale < 1) is measured on the map itself: the
        # optimum between the query cells' centres, in lattice px (map length x scale).
        if geo is not None and not np.array_equal(geo.free, arena.measured_space):
            raise ValueError("the shared Geodesic is of another free space")
        self.geo = Geodesic(arena.measured_space) if geo is None else geo
        self.free_area = float((arena.free_space | (arena.sources > 0)).sum())   # what a blob can cover
        self._pairs = {}
        # Distance (px) from each cell centre to the nearest non-free cell or the lattice edge.
        self.clearance = ndimage.distance_transform_edt(np.pad(arena.free_space, 1))[1:-1, 1:-1]

    def pair(self, i=0, j=1):
        """(length, polyline) of the optimum between sources i and j (0-based)."""
        if (i, j) not in self._pairs:
            if self.arena.reference is None:
                self._pairs[(i, j)] = optimum_store.shortest(self.geo, self.points[i], self.points[j])
            else:
                s = self.arena.scale
                (ax, ay), (bx, by) = self.arena.query[i], self.arena.query[j]
                length, poly = optimum_store.shortest(self.geo, (ax + 0.5, ay + 0.5), (bx + 0.5, by + 0.5))
                self._pairs[(i, j)] = (length * s, None if poly is None else np.asarray(poly) * s)
        return self._pairs[(i, j)]

    def prepare(self):
        """Every pair of sources measured now, then the visibility graphs let go: a run reads
        these optima only at its end, and the graph (12 bytes per edge, about 400 MB for Fig.
        1's arena) would otherwise sit in memory beside the compiler's.  A pair asked for
        later is still answered (its graph is built again)."""
        n = len(self.points)
        for i in range(n):
            for j in range(i + 1, n):
                self.pair(i, j)
        self.geo.release()
        return self

    def octile(self, i=0, j=1):
        """Octile optimum between the cells holding sources i and j, in lattice px; a map drawn
        at a lattice scale k (or 1/n) is measured on the map itself (its cells), times k."""
        key = ("octile", i, j)
        if key not in self._pairs:
            k = self.arena.scale
            if self.arena.reference is not None:
                self._pairs[key] = reference_octile(self.arena, i, j)
            else:
                a, b = (tuple(int(v) for v in np.floor(self.points[m] / k)) for m in (i, j))
                free = self.arena.free_space[k // 2::k, k // 2::k] if k > 1 else self.arena.free_space
                self._pairs[key] = k * octile_length(free, a, b)
        return self._pairs[key]

    def mst_length(self, which=None):
        """Length of the minimum spanning tree of the sources under geodesic distance."""
        which = list(range(len(self.points))) if which is None else list(which)
        n = len(which)
        d = np.zeros((n, n))
        for a in range(n):
            for b in range(a + 1, n):
                d[a, b] = self.pair(which[a], which[b])[0]
        return float(minimum_spanning_tree(d).sum())


def _densify(poly, step=0.5):
    pts = [poly[0]]
    for a, b in zip(poly[:-1], poly[1:]):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
        pts.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(pts)


def hausdorff(p, q):
    a, b = _densify(np.asarray(p, float)), _densify(np.asarray(q, float))
    return float(max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0]))


def _bbox(mask, margin=1):
    ys, xs = np.nonzero(mask)
    y0, x0 = max(ys.min() - margin, 0), max(xs.min() - margin, 0)
    return y0, x0, ys.max() + margin + 1, xs.max() + margin + 1


def cropped_shortest(mask, p, q):
    """Euclidean geodesic inside ``mask`` computed on its bounding box only."""
    y0, x0, y1, x1 = _bbox(mask)
    off = np.array([x0, y0], float)
    length, poly = Geodesic(mask[y0:y1, x0:x1]).shortest(np.asarray(p) - off, np.asarray(q) - off)
    return length, (None if poly is None else poly + off)


def distance_to_path(shape, poly):
    """(H, W) float: each cell's distance (px) to the nearest cell the polyline passes through."""
    pts = _densify(np.asarray(poly, float))
    on = np.zeros(shape, bool)
    cx = np.clip(np.floor(pts[:, 0]).astype(int), 0, shape[1] - 1)
    cy = np.clip(np.floor(pts[:, 1]).astype(int), 0, shape[0] - 1)
    on[cy, cx] = True
    return ndimage.distance_transform_edt(~on)


def side_branches(comp_mask, dist):
    """(count, area px) of a connecting component's side branches: its 8-connected pieces more
    than SINGLE_PATH_RADIUS px from its own shortest path (``dist``: distance_to_path) that hold
    at least BRANCH_MIN_AREA cells.  A dead end still withdrawing, or the far arm of a loop, is
    one such piece; a band that hugs its path has none."""
    far = comp_mask & (dist > SINGLE_PATH_RADIUS)
    if not far.any():
        return 0, 0
    lab, _ = ndimage.label(far, np.ones((3, 3), bool))
    areas = np.bincount(lab.ravel())[1:]
    big = areas[areas >= BRANCH_MIN_AREA]
    return int(big.size), int(big.sum())


def _read(occ, opt, pair, closing):
    """Blob mask, its labels, and the connecting component of the pair (or None)."""
    mask = blob_mask(occ, opt.arena, closing)
    lab, _ = components(mask)
    comp = source_components(lab, opt.arena)
    i, j = pair
    found = bool(comp[i] and comp[i] == comp[j])
    return mask, (lab == comp[i]) if found else None


def frame_summary(occ, opt: ArenaOptimum, pair=(0, 1), closing=3, thin_width=THIN_WIDTH,
                  max_spread=MAX_SPREAD, max_cover=MAX_COVER) -> dict:
    """Cheap per-snapshot reading: connected, width, path found, loops, single path, octile ratio.

    ``connected``: one 4-connected blob component holds both sources.  ``width``: that
    component's mean band width (:func:`blob.band_width`); ``spread``: its area per px of
    the optimal octile path; ``cover``: its share of the free space.  ``path_found``:
    connected and thin (``width <= thin_width``, ``spread <= max_spread`` and ``cover <=
    max_cover``); a filled blob is never a path, and its ratios are NaN.  ``single_path``: path
    found, no loop, and 95 % of the component within SINGLE_PATH_RADIUS px of its own octile
    shortest path.  ``n_branches``, ``branch_area``: the component's side branches and the px
    they hold (:func:`side_branches`).  Uses the octile metric (exact
    Dijkstra between the sources' cells); the any-angle one is in :func:`path_metrics`."""
    return _summary(occ, opt, pair, closing, thin_width, max_spread, max_cover)[0]


def _summary(occ, opt, pair, closing, thin_width=THIN_WIDTH, max_spread=MAX_SPREAD, max_cover=MAX_COVER):
    """(frame_summary dict, connecting component mask if a path is found, else None)."""
    mask, cm = _read(occ, opt, pair, closing)
    out = {"connected": cm is not None, "width": float("nan"), "spread": float("nan"), "cover": float("nan"),
           "path_found": False, "n_loops": loops(mask),
           "population": int(np.asarray(occ).sum()), "blob_area": int(mask.sum()), "single_path": False,
           "octile_ratio": float("nan"), "path_spread": float("nan"), "n_branches": 0, "branch_area": 0}
    if cm is None:
        return out, None
    i, j = pair
    y0, x0, y1, x1 = _bbox(cm)
    a = tuple(int(v) for v in np.floor(opt.points[i]) - [x0, y0])
    b = tuple(int(v) for v in np.floor(opt.points[j]) - [x0, y0])
    length, poly = octile_path(cm[y0:y1, x0:x1], a, b)
    out["width"] = band_width(cm)
    out["spread"] = float(cm.sum()) / opt.octile(i, j)
    out["cover"] = float(cm.sum()) / opt.free_area
    if not (out["width"] <= thin_width and out["spread"] <= max_spread and out["cover"] <= max_cover):
        return out, None
    out["path_found"] = True
    out["octile_ratio"] = length / opt.octile(i, j)
    crop = cm[y0:y1, x0:x1]
    dist = distance_to_path(crop.shape, poly)
    out["path_spread"] = float(np.percentile(dist[crop], 95))
    out["n_branches"], out["branch_area"] = side_branches(crop, dist)
    out["single_path"] = bool(out["n_loops"] == 0 and out["path_spread"] <= SINGLE_PATH_RADIUS)
    return out, cm


def path_metrics(occ, opt: ArenaOptimum, pair=(0, 1), closing=3, with_path=False) -> dict:
    """All metrics of one frame for the path between two sources (0-based indices);
    ``with_path`` adds ``path``, the blob's path as a list of [x, y] points (None if none)."""
    out, cm = _summary(occ, opt, pair, closing)
    i, j = pair
    opt_len, opt_poly = opt.pair(i, j)
    nan = float("nan")
    out.update(optimal_length=opt_len, path_length=nan, length_ratio=nan, hausdorff=nan,
               band_width=nan, clearance_min=nan, clearance_mean=nan)
    if with_path:
        out["path"] = None
    if cm is None:
        return out
    length, poly = cropped_shortest(cm, opt.points[i], opt.points[j])
    if with_path:
        out["path"] = np.asarray(poly, float).round(3).tolist()
    out["path_length"] = length
    out["length_ratio"] = length / opt_len if opt_len > 0 else nan
    out["band_width"] = float(cm.sum()) / length if length > 0 else nan
    out["hausdorff"] = hausdorff(poly, opt_poly)
    samples = _densify(poly)
    cx = np.clip(np.floor(samples[:, 0]).astype(int), 0, opt.arena.shape[1] - 1)
    cy = np.clip(np.floor(samples[:, 1]).astype(int), 0, opt.arena.shape[0] - 1)
    c = opt.clearance[cy, cx]
    out["clearance_min"], out["clearance_mean"] = float(c.min()), float(c.mean())
    return out


def network_metrics(occ, opt: ArenaOptimum, closing=3) -> dict:
    """Multi-source: which sources are connected, skeleton length of their component(s), and
    the geodesic MST of the sources."""
    arena = opt.arena
    mask = blob_mask(occ, arena, closing)
    lab, _ = components(mask)
    comp = source_components(lab, arena)
    groups = {}
    for k, c in enumerate(comp, 1):
        groups.setdefault(int(c), []).append(k)
    connected = [g for c, g in sorted(groups.items()) if c]
    net = np.isin(lab, [c for c in set(comp.tolist()) if c])
    mst = opt.mst_length()
    length = skeleton_length(net)
    return {"sources_connected": bool(len(connected) == 1 and len(connected[0]) == arena.n_sources),
            "source_groups": connected, "network_length": length, "mst_length": mst,
            "network_ratio": length / mst if mst > 0 else float("nan"), "n_loops": loops(mask)}


def series_metrics(frames, times, opt: ArenaOptimum, pair=(0, 1), closing=3) -> dict:
    """Time-resolved metrics over snapshot frames (n, H, W).

    ``single_path_step``: first snapshot whose blob holds a single path (see
    SINGLE_PATH_RADIUS).  ``converged_step``: first snapshot from which every later snapshot
    holds a single path whose (octile) ratio differs from this one's by less than 0.5 %.
    ``readout_step`` (the readout rule): the last snapshot at which a path is found (the blob
    joins the sources as a thin network, see :func:`frame_summary`); None where none is, and
    then the run reports no path.
    """
    rows = [frame_summary(f, opt, pair, closing) for f in frames]
    single = np.array([r["single_path"] for r in rows])
    ratio = np.array([r["octile_ratio"] for r in rows])
    found = np.array([r["path_found"] for r in rows])
    single_step = int(times[np.argmax(single)]) if single.any() else None
    conv = None
    for k in range(len(rows) - 1, -1, -1):
        if not single[k]:
            break
        if np.all(np.abs(ratio[k:] - ratio[k]) < CONVERGED_TOL * ratio[k]):
            conv = k
    ro = int(np.flatnonzero(found)[-1]) if found.any() else None
    return {
        "single_path_step": single_step,
        "converged_step": int(times[conv]) if conv is not None else None,
        "readout_step": None if ro is None else int(times[ro]),
        "readout_index": ro,
        "series": {
            "t": [int(t) for t in times],
            "path_found": found.tolist(),
            "connected": [r["connected"] for r in rows],
            "width": [r["width"] for r in rows],
            "spread": [r["spread"] for r in rows],
            "cover": [r["cover"] for r in rows],
            "single_path": single.tolist(),
            "n_loops": [r["n_loops"] for r in rows],
            "octile_ratio": ratio.tolist(),
            "population": [r["population"] for r in rows],
        },
    }
