"""Octile optima on a free-space mask (host side, NumPy/SciPy): 8-connected moves between
cell centres, straight 1, diagonal sqrt(2), a diagonal allowed only when both orthogonal
neighbours are free (no corner cutting); exact Dijkstra (``scipy.sparse.csgraph``).  The
any-angle optimum is in geodesic.py.

Cells are given as ``(col, row)``; ``free`` is an (H, W) bool mask.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

SQRT2 = math.sqrt(2.0)



def _shift(a, dy, dx):
    """View of ``a`` at offset (dy, dx), cropped so it aligns with :func:`_base`."""
    h, w = a.shape
    return a[max(0, dy):h + min(0, dy), max(0, dx):w + min(0, dx)]


def _base(a, dy, dx):
    h, w = a.shape
    return a[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]


def _octile_graph(free):
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == dy == 0:
                continue
            ok = _base(free, dy, dx) & _shift(free, dy, dx)
            if dx and dy:  # no corner cutting: both orthogonal neighbours free
                ok &= _crop(free, dy, 0, dx) & _crop(free, 0, dx, dy)
            rows.append(_base(idx, dy, dx)[ok])
            cols.append(_shift(idx, dy, dx)[ok])
            vals.append(np.full(int(ok.sum()), SQRT2 if dx and dy else 1.0))
    n = h * w
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def _crop(a, dy, dx, other):
    """Neighbour at offset (dy, dx) of each base cell of a diagonal move whose other offset is ``other``."""
    h, w = a.shape
    if dx == 0:   # vertical neighbour, base cropped for a horizontal offset ``other``
        return a[max(0, dy):h + min(0, dy), max(0, -other):w - max(0, other)]
    return a[max(0, -other):h - max(0, other), max(0, dx):w + min(0, dx)]


def octile_distances(free, start_cell):
    """(H, W) float64 octile distance from cell ``start_cell=(col, row)``; inf where unreachable."""
    free = np.asarray(free, bool)
    h, w = free.shape
    c, r = start_cell
    if not free[r, c]:
        return np.full((h, w), np.inf)
    d = csgraph.dijkstra(_octile_graph(free), indices=r * w + c)
    return d.reshape(h, w)


def octile_length(free, start_cell, goal_cell):
    """Octile optimum between two cells given as (col, row); inf if disconnected."""
    c, r = goal_cell
    return float(octile_distances(free, start_cell)[r, c])


def route_reach(free, start_cell, goal_cell):
    """Octile distance from the optimal route between two cells (col, row) (every cell on some
    octile shortest path) to the free cell of their component furthest from it; inf if they
    are disconnected.  How far a dead end can reach from the path: a shrinking blob keeps
    each dead end's band until its tip has withdrawn to the route (docs/design-notes.md,
    *The shrink model on the benchmark maps*)."""
    free = np.asarray(free, bool)
    ds, dg = octile_distances(free, start_cell), octile_distances(free, goal_cell)
    best = ds[goal_cell[1], goal_cell[0]]
    if not np.isfinite(best):
        return math.inf
    route = np.isfinite(ds) & (np.abs(ds + dg - best) <= 1e-9 * max(best, 1.0))
    d = csgraph.dijkstra(_octile_graph(free), indices=np.flatnonzero(route), min_only=True)
    return float(d.reshape(free.shape)[np.isfinite(ds)].max())


def octile_path(free, start_cell, goal_cell):
    """(length, (n, 2) polyline of cell centres (x, y)) for the octile optimum; (inf, None) if none."""
    free = np.asarray(free, bool)
    h, w = free.shape
    s = start_cell[1] * w + start_cell[0]
    g = goal_cell[1] * w + goal_cell[0]
    if not (free.flat[s] and free.flat[g]):
        return math.inf, None
    d, pred = csgraph.dijkstra(_octile_graph(free), indices=s, return_predecessors=True)
    if not np.isfinite(d[g]):
        return math.inf, None
    path = [g]
    while path[-1] != s:
        path.append(pred[path[-1]])
    path = np.array(path[::-1])
    return float(d[g]), np.stack([path % w + 0.5, path // w + 0.5], 1)


def reference_octile(arena, i=0, j=1):
    """Octile optimum (lattice px) between the query cells of sources i and j of an arena drawn
    coarser than its map (``Arena.reference``): measured on the map, times the scale.  Shared
    by the host reading (metrics.ArenaOptimum) and the native one (native.make_headline)."""
    return arena.scale * octile_length(arena.reference, arena.query[i], arena.query[j])
