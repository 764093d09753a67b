"""Reading a blob from an occupancy frame (host side, SciPy / scikit-image).

The blob mask is the occupancy closed by a 3x3 square (dilate, then erode with the lattice
edge treated as set so the border is not eaten), restricted to passable cells, with the
source pixels added: a source is reached when the blob touches it.  Connectivity is
4-neighbour, the one an any-angle or octile path can traverse (two cells meeting only at
a corner cannot be passed between).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, sparse
from skimage.morphology import skeletonize

from .native import inner_distance_host

_SQ3 = np.ones((3, 3), bool)
_FOUR = ndimage.generate_binary_structure(2, 1)


def close(occ, size=3):
    """Binary closing by a size x size square, the lattice edge counting as set for the erosion."""
    if size <= 1:
        return np.asarray(occ, bool)
    s = np.ones((size, size), bool)
    d = ndimage.binary_dilation(occ, s)
    return ndimage.binary_erosion(d, s, border_value=1)


def blob_mask(occ, arena, closing=3, space=None):
    """(H, W) bool blob: closed occupancy on ``space`` (default the arena's free space), plus
    the source pixels.

    Obstacle cells are left out by default (in exposure mode agents may cover them; a path
    may not)."""
    space = arena.free_space if space is None else space
    return (close(occ, closing) & space) | (arena.sources > 0)


def components(mask):
    """(labels (H, W) int32, n) of 4-connected components."""
    lab, n = ndimage.label(mask, structure=_FOUR)
    return lab, n


def source_components(labels, arena):
    """(S,) int: the component label holding each source (0 if none)."""
    out = []
    for k in range(1, arena.n_sources + 1):
        vals = labels[arena.sources == k]
        vals = vals[vals > 0]
        out.append(int(np.bincount(vals).argmax()) if vals.size else 0)
    return np.array(out)


def loops(mask, min_area=1):
    """Number of independent loops: holes (8-connected background components not reaching the
    lattice edge) of at least ``min_area`` cells.  With 4-connected foreground and 8-connected
    background this is the first Betti number of the blob."""
    bg, n = ndimage.label(np.pad(~mask, 1, constant_values=True), structure=_SQ3)
    if n <= 1:
        return 0
    areas = np.bincount(bg.ravel())
    outside = bg[0, 0]
    return int(sum(1 for k in range(1, n + 1) if k != outside and areas[k] >= min_area))


def skeleton_graph(mask):
    """Centreline of the mask as a graph.

    Returns (coords (n, 2) int (x, y) of skeleton pixels, adjacency (n, n) scipy sparse with
    edge lengths 1 or sqrt(2)).  A diagonal edge is dropped where the two pixels also share an
    orthogonal skeleton neighbour, so corners are not counted twice."""
    sk = skeletonize(np.asarray(mask, bool))
    ys, xs = np.nonzero(sk)
    idx = -np.ones(sk.shape, np.int64)
    idx[ys, xs] = np.arange(ys.size)
    pad = np.pad(idx, 1, constant_values=-1)
    rows, cols, vals = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        nb = pad[ys + 1 + dy, xs + 1 + dx]
        ok = nb >= 0
        if dx and dy:
            via1 = pad[ys + 1, xs + 1 + dx] >= 0
            via2 = pad[ys + 1 + dy, xs + 1] >= 0
            ok &= ~(via1 | via2)
        rows.append(np.arange(ys.size)[ok])
        cols.append(nb[ok])
        vals.append(np.full(int(ok.sum()), math.sqrt(2) if dx and dy else 1.0))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    adj = sparse.coo_matrix((np.r_[v, v], (np.r_[r, c], np.r_[c, r])), shape=(ys.size, ys.size)).tocsr()
    return np.stack([xs, ys], 1), adj


def skeleton_length(mask):
    """Total centreline length (px) of the mask."""
    _, adj = skeleton_graph(mask)
    return float(adj.sum() / 2)


def inner_distance(mask):
    """(H, W) octile distance from each cell of ``mask`` to the nearest cell outside it (cells
    off the lattice count as outside); 0 outside.  Computed by native.inner_distance (one
    compiled min-plus relaxation per lattice shape), so host and in-jit readings agree by
    construction; a NumPy relaxation took seconds per frame on a 512x512 map."""
    return inner_distance_host(np.asarray(mask, bool))


def band_width(component):
    """Mean band width (px) of a component mask: ``4 * mean inner distance - 2``, exact for a
    straight band of even width (inner distances 1, 2, .., w/2, w/2, .., 1)."""
    component = np.asarray(component, bool)
    if not component.any():
        return math.inf
    return float(4.0 * inner_distance(component)[component].mean() - 2.0)
