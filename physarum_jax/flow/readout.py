"""Reading a tube network: the path that follows the flux, and whether it is all that is left.

The readout starts at the source and, at each node, takes the edge that carries the most flux
out of it, until it reaches the sink.  Potentials fall strictly along it, so it never loops.
It follows the flux, not the conductivity: a network whose thick tubes still branch or loop
reads the route the current takes, and the support test says whether anything else remains.
"""
from __future__ import annotations

import numpy as np

SUPPORT_TOL = 1e-3   # ours: a tube is part of the network while D >= this share of the largest D


def follow_flux(graph, flux, source, sink):
    """(nodes, edges) of the walk from ``source`` along the largest outgoing flux, or None if it
    stalls (no outgoing flux) before the ``sink``.  ``flux``: (E,) from edge end i to end j."""
    flux = np.asarray(flux, np.float64)
    i, j = graph.edges[:, 0], graph.edges[:, 1]
    # Outgoing flux per (node, edge): edge e leaves i with +flux, leaves j with -flux.
    tail = np.concatenate([i, j])
    head = np.concatenate([j, i])
    out = np.concatenate([flux, -flux])
    order = np.argsort(tail, kind="stable")
    tail, head, out = tail[order], head[order], out[order]
    eid = np.concatenate([np.arange(len(i)), np.arange(len(i))])[order]
    start = np.searchsorted(tail, np.arange(graph.n_nodes + 1))
    nodes, edges, node = [int(source)], [], int(source)
    for _ in range(graph.n_nodes):
        if node == sink:
            return np.array(nodes), np.array(edges, np.int64)
        a, b = start[node], start[node + 1]
        if a == b:
            return None
        k = a + int(np.argmax(out[a:b]))
        if out[k] <= 0:
            return None
        node = int(head[k])
        nodes.append(node)
        edges.append(int(eid[k]))
    return None


def reading(graph, lengths, conductivity, flux, source, sink):
    """One snapshot's reading: ``path_found`` (the walk reaches the sink), ``path_length`` (px,
    the walk's edge lengths summed), ``support`` (tubes with D >= SUPPORT_TOL of the largest),
    ``single_path`` (the support is exactly the walk's edges), the walk's ``nodes`` and the
    share of I0 its weakest edge carries (``path_flux``)."""
    d = np.asarray(conductivity)
    sup = d >= SUPPORT_TOL * d.max()
    walk = follow_flux(graph, flux, source, sink)
    out = {"path_found": walk is not None, "path_length": float("nan"), "support": int(sup.sum()),
           "single_path": False, "nodes": None, "path_flux": float("nan")}
    if walk is None:
        return out
    nodes, edges = walk
    out["nodes"] = nodes
    out["path_length"] = float(np.asarray(lengths, np.float64)[edges].sum())
    out["path_flux"] = float(np.abs(np.asarray(flux)[edges]).min()) if len(edges) else 1.0
    out["single_path"] = bool(sup[edges].all() and sup.sum() == len(edges))
    return out
