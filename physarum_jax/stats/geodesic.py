"""Euclidean (any-angle) optima on a free-space mask (host side, NumPy/SciPy); the octile
optimum is in octile.py.

The any-angle optimum is the shortest path in continuous space.  Each blocked cell is the
  closed unit square [x, x+1] x [y, y+1]; paths may touch blocked edges and corners but not
  squeeze through a point where two blocked cells meet diagonally (Polyanya's convention),
  and the lattice edge is a wall.  Method: Dijkstra over lattice corner points with every
  primitive move of Chebyshev length <= ``radius`` whose segment stays in free space, then
  greedy line-of-sight string pulling of the found path.  Pinch points are split into one
  node per free quadrant so no path squeezes through them.  Accuracy against Polyanya is
  measured in tests and stated in docs/accuracy.md.

Coordinates are continuous ``(x, y)``: x along columns, y along rows; the centre of cell
(col c, row r) is (c + 0.5, r + 0.5).  ``free`` is an (H, W) bool mask.
"""
from __future__ import annotations

from functools import lru_cache
import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

# Moves of Chebyshev length <= 8: max error 0.03 % against Polyanya on the benchmark maps.
DEFAULT_RADIUS = 8
ANCHOR_SLOTS = 8   # a point's anchors: at most its cell's 4 corners, each with its pinch twin


@lru_cache(maxsize=None)
def primitive_moves(radius):
    """Primitive lattice vectors (dx, dy) with max(|dx|, |dy|) <= radius, and for each the
    cells (i, j) relative to its start point whose open interior the segment crosses."""
    moves = []
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if (dx or dy) and math.gcd(abs(dx), abs(dy)) == 1:
                moves.append((dx, dy, _crossed_cells(0.0, 0.0, float(dx), float(dy))))
    return moves


def _crossed_cells(x0, y0, x1, y1):
    """Cells whose interior the open segment crosses, and for axis-aligned stretches the pairs
    of cells beside it.  Returns a tuple of entries: ((i, j),) for a crossed cell or
    ((i, j), (k, l)) for a stretch along a grid line (one of the two must be free)."""
    ts = {0.0, 1.0}
    dx, dy = x1 - x0, y1 - y0
    for a0, da in ((x0, dx), (y0, dy)):
        if da:
            lo, hi = sorted((a0, a0 + da))
            for k in range(math.ceil(lo), math.floor(hi) + 1):
                t = (k - a0) / da
                if 0 < t < 1:
                    ts.add(t)
    ts = sorted(ts)
    out = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        tm = 0.5 * (t0 + t1)
        mx, my = x0 + tm * dx, y0 + tm * dy
        onx, ony = _on_int(mx), _on_int(my)
        if onx and ony:
            continue
        if onx:   # vertical stretch on x = mx: cells left and right
            out.append(((round(mx) - 1, math.floor(my)), (round(mx), math.floor(my))))
        elif ony:
            out.append(((math.floor(mx), round(my) - 1), (math.floor(mx), round(my))))
        else:
            out.append(((math.floor(mx), math.floor(my)),))
    return tuple(out)


def _on_int(v, eps=1e-9):
    return abs(v - round(v)) < eps


def _interior_lattice_points(x0, y0, x1, y1):
    dx, dy = x1 - x0, y1 - y0
    if not (float(x0).is_integer() and float(y0).is_integer() and float(x1).is_integer() and float(y1).is_integer()):
        pts = []
        # Lattice points on a segment from a non-lattice start: check crossings of x = k.
        for k in range(math.ceil(min(x0, x1)), math.floor(max(x0, x1)) + 1):
            if dx:
                t = (k - x0) / dx
                if 0 < t < 1 and _on_int(y0 + t * dy):
                    pts.append((k, round(y0 + t * dy)))
        if not dx and _on_int(x0):
            for k in range(math.ceil(min(y0, y1)), math.floor(max(y0, y1)) + 1):
                t = (k - y0) / dy
                if 0 < t < 1:
                    pts.append((round(x0), k))
        return pts
    g = math.gcd(int(abs(dx)), int(abs(dy)))
    return [(int(x0 + dx * i // g), int(y0 + dy * i // g)) for i in range(1, g)]


class FreeSpace:
    """Any-angle geodesics on one free-space mask; build once, query many times."""

    def __init__(self, free, radius=DEFAULT_RADIUS):
        self.free = np.asarray(free, bool)
        self.h, self.w = self.free.shape
        self.radius = radius
        r = radius + 1
        self._pad = np.pad(self.free, r, constant_values=False)
        self._r = r
        self._graph = None

    # cell lookups (outside the lattice = blocked)
    def cell_free(self, i, j):
        return bool(self._pad[j + self._r, i + self._r])

    def is_pinch(self, x, y):
        a, b = self.cell_free(x - 1, y - 1), self.cell_free(x, y)
        c, d = self.cell_free(x, y - 1), self.cell_free(x - 1, y)
        return (a and b and not c and not d) or (c and d and not a and not b)

    def segment_free(self, p, q):
        """Whether the straight segment p -> q ((x, y) points) lies in free space."""
        for entry in _crossed_cells(p[0], p[1], q[0], q[1]):
            if len(entry) == 1:
                if not self.cell_free(*entry[0]):
                    return False
            elif not (self.cell_free(*entry[0]) or self.cell_free(*entry[1])):
                return False
        return not any(self.is_pinch(x, y) for x, y in _interior_lattice_points(p[0], p[1], q[0], q[1]))

    def _grid(self, i, j):
        """(H+1, W+1) bool view: for every lattice point (x, y), whether cell (x+i, y+j) is free."""
        r = self._r
        return self._pad[r + j:r + j + self.h + 1, r + i:r + i + self.w + 1]

    def _build(self):
        """Sparse graph over lattice points (index y*(W+1)+x) plus one extra node per pinch point
        and a last, virtual node whose row each query fills with its start's anchors.

        Built straight into CSR (a count pass, then a fill pass over the moves) with int32
        indices and float64 lengths, so that no COO copy of the ~10^7-10^8 edges is ever held;
        within a row the edges keep the move order, as a COO build would give them."""
        h, w, n = self.h, self.w, (self.h + 1) * (self.w + 1)
        quad = {k: self._grid(i, j) for k, (i, j) in
                {"nw": (-1, -1), "ne": (0, -1), "sw": (-1, 0), "se": (0, 0)}.items()}
        keep = (quad["nw"] | quad["ne"] | quad["sw"] | quad["se"]).ravel()
        pinch_a = (quad["nw"] & quad["se"] & ~quad["ne"] & ~quad["sw"]).ravel()   # SE side: the alt node
        pinch_b = (quad["ne"] & quad["sw"] & ~quad["nw"] & ~quad["se"]).ravel()   # SW side: the alt node
        pin = np.flatnonzero(pinch_a | pinch_b)
        alt = np.full(n, -1, np.int64)
        alt[pin] = n + np.arange(pin.size)
        self._alt, self._pinch_a, self._pinch_b = alt, pinch_a, pinch_b
        self._n = n + int(pin.size)
        moves = primitive_moves(self.radius)

        def edges(dx, dy, crossed):
            ok = np.ones((h + 1, w + 1), bool)
            for entry in crossed:
                ok &= self._grid(*entry[0]) if len(entry) == 1 else self._grid(*entry[0]) | self._grid(*entry[1])
            # the far end inside the lattice: x + dx in [0, W], y + dy in [0, H]
            ok[:, :max(0, -dx)] = False
            ok[:, w + 1 - max(0, dx):] = False
            ok[:max(0, -dy), :] = False
            ok[h + 1 - max(0, dy):, :] = False
            a = np.flatnonzero(ok.ravel() & keep)
            return self._endpoint(a, dx, dy), self._endpoint(a + dy * (w + 1) + dx, -dx, -dy)

        rows = self._n + 1   # the virtual start node is the last
        count = np.zeros(rows + 1, np.int64)
        for dx, dy, crossed in moves:
            count[1:] += np.bincount(edges(dx, dy, crossed)[0], minlength=rows)
        count[rows] += ANCHOR_SLOTS
        indptr = np.cumsum(count)
        indices = np.empty(indptr[-1], np.int32)
        data = np.empty(indptr[-1], np.float64)
        cursor = indptr[:-1].copy()
        for dx, dy, crossed in moves:
            a, b = edges(dx, dy, crossed)
            at = cursor[a]
            indices[at], data[at] = b, math.hypot(dx, dy)
            cursor[a] += 1
        self._graph = sparse.csr_matrix((data, indices, indptr.astype(np.int32)), shape=(rows, rows))
        self._set_anchors([], [])

    def _set_anchors(self, ids, costs):
        """Point the virtual node's ANCHOR_SLOTS edges at ``ids`` with lengths ``costs``; the
        unused slots are loops on itself (never relaxed)."""
        g, v = self._graph, self._n
        lo = g.indptr[v]
        g.indices[lo:lo + ANCHOR_SLOTS] = v
        g.data[lo:lo + ANCHOR_SLOTS] = 1.0
        g.indices[lo:lo + len(ids)] = ids
        g.data[lo:lo + len(ids)] = costs

    def _endpoint(self, nodes, dx, dy):
        """Node id at lattice points ``nodes`` for a segment leaving in direction (dx, dy):
        at a pinch point, the alt node serves the SE (type a) or SW (type b) free quadrant."""
        out = nodes.astype(np.int64).copy()
        pa, pb = self._pinch_a[nodes], self._pinch_b[nodes]
        # Direction into SE: dx >= 0 and dy >= 0 (axis moves along a free SE edge too).
        se = (dx >= 0) & (dy >= 0)
        sw = (dx <= 0) & (dy >= 0)
        use = (pa & se) | (pb & sw)
        out[use] = self._alt[nodes[use]]
        return out

    def _anchor(self, p):
        """Graph nodes to start from for point p, with the straight-line cost to each."""
        x, y = p
        if float(x).is_integer() and float(y).is_integer():
            x, y = int(x), int(y)
            base = y * (self.w + 1) + x
            if self._alt[base] < 0:
                return [base], [0.0]
            # A query point on a pinch point belongs to the cell whose top-left corner it is
            # (the Moving AI convention: scenario cell (x, y) is the corner point (x, y)).
            if self.cell_free(x, y):
                return [int(self._endpoint(np.array([base]), 1, 1)[0])], [0.0]
            return [base, int(self._alt[base])], [0.0, 0.0]
        ids, costs = [], []
        for cx in (math.floor(x), math.ceil(x)):
            for cy in (math.floor(y), math.ceil(y)):
                if 0 <= cx <= self.w and 0 <= cy <= self.h and self.segment_free(p, (cx, cy)):
                    base = cy * (self.w + 1) + cx
                    for nid in [base] + ([int(self._alt[base])] if self._alt[base] >= 0 else []):
                        ids.append(nid)
                        costs.append(math.hypot(cx - x, cy - y))
        return ids, costs

    def point_free(self, p):
        x, y = p
        fx, fy = math.floor(x), math.floor(y)
        cands = {(fx, fy)}
        if float(x).is_integer():
            cands.add((fx - 1, fy))
        if float(y).is_integer():
            cands |= {(cx, fy - 1) for cx, _ in list(cands)}
        return 0 <= x <= self.w and 0 <= y <= self.h and any(self.cell_free(*c) for c in cands)

    def _node_xy(self, nid):
        n0 = (self.h + 1) * (self.w + 1)
        if nid >= n0:
            nid = int(np.flatnonzero(self._alt == nid)[0])
        return (nid % (self.w + 1), nid // (self.w + 1))

    def build(self):
        """Build the visibility graph now (it is otherwise built on the first query that needs it)."""
        if self._graph is None:
            self._build()
        return self

    def shortest(self, start, goal):
        """(length, polyline (n, 2) of (x, y)) of the any-angle shortest path; (inf, None) if none."""
        start, goal = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
        if not (self.point_free(start) and self.point_free(goal)):
            return math.inf, None
        on_pinch = any(float(p[0]).is_integer() and float(p[1]).is_integer() and self.is_pinch(int(p[0]), int(p[1]))
                       for p in (start, goal))
        if not on_pinch and self.segment_free(start, goal):
            return math.hypot(goal[0] - start[0], goal[1] - start[1]), np.array([start, goal])
        self.build()
        s_ids, s_cost = self._anchor(start)
        g_ids, g_cost = self._anchor(goal)
        if not s_ids or not g_ids:
            return math.inf, None
        # The virtual source node, joined to the start anchors.
        n = self._n
        self._set_anchors(s_ids, np.asarray(s_cost) + 1e-12)
        d, pred = csgraph.dijkstra(self._graph, indices=n, return_predecessors=True)
        tot = d[g_ids] + np.asarray(g_cost)
        k = int(np.argmin(tot))
        if not np.isfinite(tot[k]):
            return math.inf, None
        path = [g_ids[k]]
        while pred[path[-1]] != n:
            path.append(int(pred[path[-1]]))
        ids = path[::-1]
        pts = [self._node_xy(v) for v in ids]
        # Lattice query points are graph nodes themselves (keeping their pinch side).
        if tuple(map(float, pts[0])) != start:
            pts, ids = [start] + pts, [None] + ids
        if tuple(map(float, pts[-1])) != goal:
            pts, ids = pts + [goal], ids + [None]
        pts = self._pull(pts, ids)
        length = float(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts[:-1], pts[1:])))
        return length, np.array(pts, float)

    def _side_ok(self, p, nid, d):
        """A segment leaving lattice point ``p`` (graph node ``nid``) in direction ``d`` uses that
        node: at a pinch point this keeps string pulling from squeezing through it."""
        if nid is None:
            return True
        base = int(p[1]) * (self.w + 1) + int(p[0])
        if self._alt[base] < 0:
            return True
        dx, dy = np.sign(d[0]), np.sign(d[1])
        return int(self._endpoint(np.array([base]), dx, dy)[0]) == nid

    def _visible(self, p, ip, q, iq):
        d = (q[0] - p[0], q[1] - p[1])
        return (self.segment_free(p, q) and self._side_ok(p, ip, d)
                and self._side_ok(q, iq, (-d[0], -d[1])))

    def _pull(self, pts, ids):
        """Greedy line-of-sight string pulling, repeated until no vertex can be dropped."""
        changed = True
        while changed and len(pts) > 2:
            changed = False
            out, oid = [pts[0]], [ids[0]]
            i = 0
            while i < len(pts) - 1:
                j = i + 1
                while j + 1 < len(pts) and self._visible(pts[i], ids[i], pts[j + 1], ids[j + 1]):
                    j += 1
                changed |= j > i + 1
                out.append(pts[j])
                oid.append(ids[j])
                i = j
            pts, ids = out, oid
        return pts


def _scale_for(points):
    """1 if every coordinate is an integer (lattice corner), 2 if all are half-integers, else 1."""
    vals = np.asarray(points, float).ravel()
    if np.all(vals == np.round(vals)):
        return 1
    if np.all(2 * vals == np.round(2 * vals)):
        return 2
    return 1


class Geodesic:
    """Euclidean geodesics on a mask, exact-ish for corner points and for cell centres.

    Cell centres are half-integer points; for them the mask is upsampled 2x so that they
    become lattice points of the finer grid (lengths are scaled back).  Other float points
    are joined to the corners of their cell and then string-pulled.
    """

    def __init__(self, free, radius=DEFAULT_RADIUS):
        self.free = np.asarray(free, bool)
        self.radius = radius
        self._spaces = {}

    def space(self, scale):
        if scale not in self._spaces:
            m = np.kron(self.free, np.ones((scale, scale), bool)) if scale > 1 else self.free
            self._spaces[scale] = FreeSpace(m, self.radius)
        return self._spaces[scale]

    def release(self):
        """Let go of the visibility graphs built so far (a later query builds its own again)."""
        self._spaces.clear()

    def shortest(self, start, goal):
        """(length, polyline (n, 2) float (x, y)) or (inf, None)."""
        s = _scale_for([start, goal])
        length, poly = self.space(s).shortest(np.asarray(start, float) * s, np.asarray(goal, float) * s)
        return length / s, (None if poly is None else poly / s)
