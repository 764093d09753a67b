"""The flow model's graph: the free cells of an arena, joined to their 8 neighbours.

Edges have length 1 (orthogonal) or sqrt(2) (diagonal), and a diagonal edge exists only where
both cells it passes between are free (no corner cutting): the graph the octile optimum
(stats.octile.octile_length) is computed on, so that the model's shortest path and the
optimum are measured on the same graph.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
from scipy import ndimage

# (dy, dx) of the four edge directions stored once each: east, south, south-east, south-west.
DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclasses.dataclass(frozen=True, eq=False)
class Graph:
    """Host-side (numpy) graph of one map's free cells; shared by every query on that map."""

    shape: tuple             # (H, W) lattice the cells live on
    cells: np.ndarray        # (N, 2) int32 (y, x) of each node
    edges: np.ndarray        # (E, 2) int32 node indices (i, j), i < j in raster order
    length: np.ndarray       # (E,) float32 px: 1 or sqrt(2)
    component: np.ndarray    # (N,) int32 connected component of each node (0-based)

    @property
    def n_nodes(self) -> int:
        return len(self.cells)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def node_at(self, x, y) -> int:
        """The node of lattice cell (x, y); -1 where the cell is not free."""
        return int(self._index[int(y), int(x)])

    @functools.cached_property
    def _index(self):
        """(H, W) int64 node of each cell, -1 off the graph (made once, on the first lookup)."""
        idx = np.full(self.shape, -1, np.int64)
        idx[self.cells[:, 0], self.cells[:, 1]] = np.arange(self.n_nodes)
        return idx

    def to_grid(self, values, fill=0.0):
        """(H, W) array of per-node ``values`` (N,); ``fill`` off the graph."""
        out = np.full(self.shape, fill, np.asarray(values).dtype)
        out[self.cells[:, 0], self.cells[:, 1]] = values
        return out

    def edge_grid(self, values):
        """(H, W) float32: each cell's largest value over its edges (a picture of ``values``, (E,))."""
        node = np.zeros(self.n_nodes, np.float32)
        v = np.asarray(values, np.float32)
        np.maximum.at(node, self.edges[:, 0], v)
        np.maximum.at(node, self.edges[:, 1], v)
        return self.to_grid(node)


def build_graph(free: np.ndarray) -> Graph:
    """The graph of ``free`` ((H, W) bool): one node per free cell, an edge to each free
    8-neighbour, diagonals only where both orthogonal cells are free.  One mask gives one
    Graph object (kept for the last few masks), so that ``plan``'s check and its run, and every
    batch on a map, share it and the solver made for it (kirchhoff.solver)."""
    free = np.asarray(free, bool)
    return _graph_of(free.shape, np.packbits(free).tobytes())


@functools.lru_cache(maxsize=4)
def _graph_of(shape, packed) -> Graph:
    h, w = shape
    free = np.unpackbits(np.frombuffer(packed, np.uint8), count=h * w).reshape(h, w).astype(bool)
    idx = np.full((h, w), -1, np.int64)
    ys, xs = np.nonzero(free)
    idx[ys, xs] = np.arange(len(ys))
    pad = np.pad(free, 1)
    edges, lengths = [], []
    for dy, dx in DIRECTIONS:
        ok = free & pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
        if dy and dx:   # no corner cutting: both cells beside the diagonal are free
            ok &= pad[1 + dy:1 + dy + h, 1:1 + w] & pad[1:1 + h, 1 + dx:1 + dx + w]
        y, x = np.nonzero(ok)
        edges.append(np.stack([idx[y, x], idx[y + dy, x + dx]], 1))
        lengths.append(np.full(len(y), np.sqrt(2.0) if dy and dx else 1.0))
    edges = np.concatenate(edges).astype(np.int32)
    # 4-connectivity: without corner cutting a diagonal edge joins cells that are 4-joined.
    lab, _ = ndimage.label(free)
    return Graph((h, w), np.stack([ys, xs], 1).astype(np.int32), edges,
                 np.concatenate(lengths).astype(np.float32), (lab[ys, xs] - 1).astype(np.int32))
