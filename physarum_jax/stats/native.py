"""JAX-native headline metrics, callable inside jit / vmap (sweeps and tuning need no host trip).

Same blob mask as blob.py (3x3 closing, free space, sources added) and 4-connectivity.
Path length here is the **octile** metric (min-plus relaxation on the 8-neighbour graph with
no corner cutting), tested equal to the host's exact Dijkstra on the same mask.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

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


def source_distance(mask, sources, i, j):
    """Octile distance between the nearest cells of sources i and j (1-based) inside ``mask``."""
    d = octile_field(mask, sources == i)
    return jnp.min(jnp.where(sources == j, d, INF))


def path_found(mask, sources, i=1, j=2):
    return jnp.isfinite(source_distance(mask, sources, i, j))


def headline(occ, free_space, sources, optimal_octile, i=1, j=2):
    """Dict of jnp scalars: population, area, path_found, path_length (octile), length_ratio."""
    mask = blob_mask(occ, free_space, sources)
    length = source_distance(mask, sources, i, j)
    found = jnp.isfinite(length)
    return {"population": jnp.sum(occ), "area": jnp.sum(mask), "path_found": found,
            "path_length": length, "length_ratio": jnp.where(found, length / optimal_octile, INF)}


def make_headline(arena, pair=(1, 2)):
    """``f(occ) -> dict`` for one arena; the octile optimum between the pair is computed once."""
    fs = jnp.asarray(arena.free_space)
    src = jnp.asarray(arena.sources)
    i, j = pair
    opt = jax.jit(lambda: source_distance(fs | (src > 0), src, i, j))()

    def f(occ):
        return headline(occ, fs, src, opt, i, j)

    return f
