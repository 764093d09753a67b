"""The chemoattractant field: stimulus projection, deposit, diffusion and window counts.

``trail``: (H, W) float32, attractant units (negative = repellent).
"""
import functools

import jax.numpy as jnp
import numpy as np
from jax import lax

from .params import scheduled


def _column_sums(x, k, mirror=False):
    """Sum of ``x`` over the k cells of its column centred on each cell (a (k, 1)
    ``reduce_window``); off the lattice counts 0, or with ``mirror`` the edge is mirrored."""
    r = k // 2
    zero = np.zeros((), x.dtype)   # a constant: reverse-mode autodiff needs a known init value
    if mirror:
        return lax.reduce_window(jnp.pad(x, ((r, r), (0, 0)), mode="symmetric"), zero, lax.add, (k, 1), (1, 1),
                                 "VALID")
    return lax.reduce_window(x, zero, lax.add, (k, 1), (1, 1), ((r, r), (0, 0)))


def box_sum(x, k):
    """Sum of ``x`` over a k x k window centred on each cell, as two 1-D ``reduce_window``s;
    cells off the lattice count 0 (window counts)."""
    r = k // 2
    return lax.reduce_window(_column_sums(x, k), np.zeros((), x.dtype), lax.add, (1, k), (1, 1), ((0, 0), (r, r)))


def window_count(occ, k, sliced=False):
    """(H, W) float32: number of agents in the k x k window around each cell (the cell itself included).

    Exact in any order.  By default an int32 ``reduce_window`` (XLA:CPU's float one ran 2x
    slower at k = 11).  ``sliced`` (k * k <= 255): k shifted uint8 slices per axis
    (:func:`window_reduce`), for reading at a few cells (population.at_cells): the sums then
    fuse into the gather; a fused consumer of the whole lattice would pay them k times over."""
    if sliced and k * k <= 255:
        return window_reduce(occ.astype(jnp.uint8), k, jnp.add, 0).astype(jnp.float32)
    return box_sum(occ.astype(jnp.int32), k).astype(jnp.float32)


def window_reduce(x, k, op, fill):
    """``op`` (associative, commutative) over the k x k window around each cell of ``x``, as
    k shifted slices per axis; off the lattice counts as ``fill``.  For exact (integer) ops."""
    r, (h, w) = k // 2, x.shape
    x = jnp.pad(x, r, constant_values=fill)
    rows = functools.reduce(op, [x[i:i + h] for i in range(k)])
    return functools.reduce(op, [rows[:, j:j + w] for j in range(k)])


def diffusion_sum(x, k, mirror=False):
    """The k x k window sum of the field: :func:`_column_sums`, then the row's k shifted slices
    added in the window's order, as a ``reduce_window`` adds them (so the same bits), which XLA
    fuses with the scaling that follows into one pass; a (1, k) ``reduce_window`` ran 2x
    slower than the (k, 1) one (docs/performance.md).  Off the lattice counts 0, or with
    ``mirror`` the edge is mirrored (zero flux)."""
    r, w = k // 2, x.shape[1]
    rows = jnp.pad(_column_sums(x, k, mirror), ((0, 0), (r, r)), mode="symmetric" if mirror else "constant")
    return functools.reduce(jnp.add, [rows[:, j:j + w] for j in range(k)])


def diffuse(trail, damping, k=3, edge="wall", wall=None, absorption=0.0):
    """6.2: k x k mean filter at every site, then multiply by ``damping``.  ``edge="wall"``:
    beyond the lattice lies wall whose trail has decayed to 0, so trail diffusing off the edge
    is lost, as into a deep wall.  ``"mirror"``: zero flux, the total conserved at damping 1.

    ``wall`` ((H, W) bool, Geometry.absorbing) and ``absorption`` (Params.wall_absorption):
    that fraction of the trail on those px is then removed, so that at 1 such a wall is a sink
    the field does not diffuse through, however thin (Jones: 0, diffusion crosses walls)."""
    out = diffusion_sum(trail, k, edge == "mirror") * (damping / (k * k))
    if wall is None:
        return out
    return out * jnp.where(wall, 1.0 - absorption, 1.0)


def exposed_obstacles(obstacle, occ, threshold, k):
    """(H, W) bool: obstacle pixels with at most ``threshold`` agents in their k x k window."""
    return obstacle & (window_count(occ, k) <= threshold)


def obstacle_stimulus(geom, occ, params, step, k, box, unit="px"):
    """(H, W) float32: the exposure-mode obstacles' repellent (6.2): ``obstacle_exposed`` at
    uncovered obstacle px, ``obstacle_covered`` under the blob, scaled by the scheduled factor.
    ``unit`` (static, Static.exposure_unit): "px" judges each px by its own window (6.2);
    "obstacle" exposes every px of an obstacle once any of its px is uncovered, so a band
    lying on a small obstacle whose other end is bare is repelled off it too.

    ``box`` (static, Static.exposure_box): the window is counted only over the obstacles'
    bounding box and a margin of k // 2, which holds every agent their windows see (beyond
    the lattice, zero padding counts none, as on the full lattice), so the counts are exact."""
    h, w = occ.shape
    y0, y1, x0, x1 = box
    r = k // 2
    ys, ye, xs, xe = max(0, y0 - r), min(h, y1 + r), max(0, x0 - r), min(w, x1 + r)
    count_occ = occ[ys:ye, xs:xe]
    obst = geom.obstacle[ys:ye, xs:xe]
    exposed = exposed_obstacles(obst, count_occ, params.exposure_threshold, k)
    if unit == "obstacle":
        lab = geom.obstacle_label[ys:ye, xs:xe]
        # Labels are dense from 1, and the box holds every obstacle, so its area bounds them.
        bare = jnp.zeros(lab.size + 1, bool).at[lab.ravel()].max(exposed.ravel())
        exposed = obst & bare[lab]
    f = scheduled(params.obstacle_factor, params.events.obstacle_step, params.events.obstacle_factor, step)
    local = jnp.where(obst, jnp.where(exposed, params.obstacle_exposed, params.obstacle_covered) * f, 0.0)
    return jnp.pad(local, ((ys, h - ye), (xs, w - xe)))


def project(trail, geom, occ, params, step, exposure_window, exposure_box=(), exposure_unit="px"):
    """Add this step's stimuli: attractant at active sources, repellent at wall edges and obstacles.
    ``exposure_box`` (static): the box round the exposure-mode obstacles (Static.exposure_box);
    () skips them, for arenas that have none.  ``exposure_unit``: Static.exposure_unit."""
    active = jnp.concatenate([jnp.zeros(1, bool), step < params.events.source_off])
    trail = trail + jnp.where(active[params.source_labels], params.source_strength, 0.0)
    wall_f = scheduled(params.wall_factor, params.events.wall_step, params.events.wall_factor, step)
    trail = trail + geom.wall_edge * (params.wall_strength * wall_f)
    if not exposure_box:
        return trail
    return trail + obstacle_stimulus(geom, occ, params, step, exposure_window, exposure_box, exposure_unit)


def deposit(trail, entered, amount):
    """Add ``amount`` at the cells an agent moved into this step (``entered``: (H, W) bool;
    one agent per cell, so this is the per-agent deposit without a scatter)."""
    return jnp.where(entered, trail + amount, trail)
