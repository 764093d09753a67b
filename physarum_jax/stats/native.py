"""JAX-native headline metrics, callable inside jit / vmap (sweeps and tuning need no host trip).

Same blob mask as blob.py (3x3 closing, free space, sources added) and 4-connectivity, and
the same reading as the host's ``frame_summary``: a path is found only where the blob joins
the pair's source points as a thin network (thresholds.THIN_WIDTH).  Path length here is the
**octile** metric (min-plus relaxation on the 8-neighbour graph with no corner cutting),
tested equal to the host's exact Dijkstra on the same mask.  Sources are 0-based, as on the
host.
"""
from __future__ import annotations

import jax
from jax import lax
import jax.numpy as jnp
import numpy as np

from .octile import reference_octile
from .thresholds import MAX_COVER, MAX_SPREAD, THIN_WIDTH

INF = jnp.float32(jnp.inf)
SQRT2 = jnp.float32(2.0 ** 0.5)


def _window(x, k, op, init):
    r = k // 2
    return lax.reduce_window(x, init, op, (k, k), (1, 1), ((r, r), (r, r)))


def close(occ, size=3):
    """Closing by a size x size square; the erosion treats the lattice edge as set."""
    d = _window(occ.astype(jnp.float32), size, lax.max, 0.0)
    return _window(d, size, lax.min, 1.0) > 0.5


def blob_mask(occ, free_space, sources, size=3):
    return (close(occ, size) & free_space) | (sources > 0)


def _shift(x, dy, dx, fill):
    """out[y, x] = x[y + dy, x + dx] (fill outside)."""
    h, w = x.shape
    p = jnp.pad(x, 1, constant_values=fill)
    return lax.dynamic_slice(p, (1 + dy, 1 + dx), (h, w))


def octile_field(mask, seed_mask, max_iter=None):
    """(H, W) float32 octile distance within ``mask`` from the cells of ``seed_mask``
    (inf where unreachable), by min-plus relaxation to a fixed point."""
    d0 = jnp.where(seed_mask & mask, 0.0, INF)
    moves = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]
    max_iter = max_iter or mask.size

    def relax(d):
        best = d
        for dy, dx in moves:
            nb = _shift(d, dy, dx, INF)
            ok = _shift(mask, dy, dx, False)
            if dy and dx:
                ok = ok & _shift(mask, dy, 0, False) & _shift(mask, 0, dx, False)
            best = jnp.minimum(best, jnp.where(ok, nb + (SQRT2 if dy and dx else 1.0), INF))
        return jnp.where(mask, best, INF)

    def cond(c):
        d, prev, i = c
        return jnp.any(d != prev) & (i < max_iter)

    def body(c):
        d, _, i = c
        return relax(d), d, i + 1

    d, _, _ = lax.while_loop(cond, body, (relax(d0), d0, jnp.int32(1)))
    return d


def inner_distance(mask):
    """(H, W) float32 octile distance from each cell of ``mask`` to the nearest cell outside it
    (cells off the lattice count as outside); 0 outside.  Min-plus relaxation, as above."""
    moves = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]

    def relax(d):
        best = d
        for dy, dx in moves:
            best = jnp.minimum(best, _shift(d, dy, dx, 0.0) + (SQRT2 if dy and dx else 1.0))
        return jnp.where(mask, best, 0.0)

    d0 = jnp.where(mask, INF, 0.0)
    d, _ = lax.while_loop(lambda c: jnp.any(c[0] != c[1]), lambda c: (relax(c[0]), c[0]), (relax(d0), d0))
    return d


_inner_jit = jax.jit(lambda m: inner_distance(m))


def inner_distance_host(mask):
    """:func:`inner_distance` of a numpy mask, as float64 numpy (blob.py's host reading)."""
    return np.asarray(_inner_jit(jnp.asarray(mask)), np.float64)


def band_width(inner, component):
    """Mean band width (px) of a component from its :func:`inner_distance`: ``4 * mean - 2``,
    exact for a straight band of even width (inner distances 1, 2, .., w/2, w/2, .., 1)."""
    n = jnp.sum(component)
    return jnp.where(n > 0, 4.0 * jnp.sum(jnp.where(component, inner, 0.0)) / jnp.maximum(n, 1) - 2.0, INF)


def headline(occ, free_space, sources, a, b, optimal_octile, thin_width, max_spread, max_cover):
    """Dict of jnp scalars for the path between cells ``a`` and ``b`` (flat indices):
    population, area (blob mask), connected, width (the connecting component's mean band
    width, :func:`band_width`), spread (its area per px of the optimal path), cover (its
    share of the free space), path_found (connected and thin: width <= ``thin_width``,
    spread <= ``max_spread``, cover <= ``max_cover``),
    path_length (octile), optimal_octile (the pair's octile optimum on the free space) and
    octile_ratio (inf unless a path is found).  The same reading as
    the host's :func:`~physarum_jax.stats.metrics.frame_summary`."""
    mask = blob_mask(occ, free_space, sources)
    d = octile_field(mask, jnp.zeros(mask.size, bool).at[a].set(True).reshape(mask.shape))
    length = d.reshape(-1)[b]
    connected = jnp.isfinite(length)
    width = jnp.where(connected, band_width(inner_distance(mask), jnp.isfinite(d)), INF)
    comp = jnp.sum(jnp.isfinite(d))
    spread = comp / optimal_octile
    cover = comp / jnp.sum(free_space | (sources > 0))
    found = connected & (width <= thin_width) & (spread <= max_spread) & (cover <= max_cover)
    return {"population": jnp.sum(occ), "area": jnp.sum(mask), "connected": connected, "width": width,
            "spread": spread, "cover": cover,
            "path_found": found, "path_length": length, "optimal_octile": jnp.float32(optimal_octile),
            "octile_ratio": jnp.where(found, length / optimal_octile, INF)}


def make_headline(arena, pair=(0, 1), thin_width=None, max_spread=None, max_cover=None):
    """``f(occ) -> dict`` of :func:`headline` for one arena, between the cells of the pair's
    source points (0-based sources, as on the host); the octile optimum is computed once."""
    fs = jnp.asarray(arena.free_space)
    src = jnp.asarray(arena.sources)
    w = arena.shape[1]
    pts = arena.source_points()
    a, b = (int(pts[k][1]) * w + int(pts[k][0]) for k in pair)
    free = fs | (src > 0)
    if arena.reference is not None:   # coarser than its map: the optimum is the map's, as on the host
        opt = jnp.float32(reference_octile(arena, *pair))
    else:
        opt = jax.jit(
            lambda: octile_field(free, jnp.zeros(free.size, bool).at[a].set(True).reshape(free.shape)).reshape(-1)[b]
        )()
    tw = jnp.float32(THIN_WIDTH if thin_width is None else thin_width)
    ms = jnp.float32(MAX_SPREAD if max_spread is None else max_spread)
    mc = jnp.float32(MAX_COVER if max_cover is None else max_cover)

    def f(occ):
        return headline(occ, fs, src, a, b, opt, tw, ms, mc)

    return f
