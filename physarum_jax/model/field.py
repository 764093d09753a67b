"""The chemoattractant field: stimulus projection, deposit, diffusion and window counts.

``trail``: (H, W) float32, attractant units (negative = repellent).
"""
import functools

from jax import lax
import jax.numpy as jnp
import numpy as np

from .params import scheduled


def pad(x, widths, mode="constant", fill=0):
    """``jnp.pad(x, widths)`` with ``fill`` (``mode="constant"``) or ``mode="symmetric"``, as a
    concatenation of its parts.  ``widths``: an int for every side, or (before, after) per axis.

    How (speed only; docs/performance.md, *How the stages are made fast*): XLA:CPU ran a pad computed into a
    buffer of its own (one read at agents' cells, a gather) at up to 2 ns per element, and
    its concatenation 3x faster.  Fused into a consumer that reads k shifted slices along the
    minor axis, though, a concatenation costs a branch per read: the row pass of
    :func:`window_sum` keeps ``jnp.pad``."""
    widths = [(widths, widths)] * x.ndim if isinstance(widths, int) else widths
    for axis, (before, after) in enumerate(widths):
        if before == after == 0:
            continue
        n = x.shape[axis]
        if mode == "symmetric" and max(before, after) > n:   # reflected more than once: rare, left to jnp.pad
            x = jnp.pad(x, [(0, 0)] * axis + [(before, after)] + [(0, 0)] * (x.ndim - axis - 1), mode="symmetric")
            continue
        if mode == "symmetric":
            parts = [lax.rev(lax.slice_in_dim(x, 0, before, axis=axis), (axis,)), x,
                     lax.rev(lax.slice_in_dim(x, n - after, n, axis=axis), (axis,))]
        else:
            side = lambda m: jnp.full(x.shape[:axis] + (m,) + x.shape[axis + 1:], fill, x.dtype)  # noqa: E731
            parts = [side(before), x, side(after)]
        x = jnp.concatenate([q for q in parts if q.shape[axis]], axis)
    return x


def _slices_reduce(x, k, axis, op=jnp.add):
    """``op`` over the k shifted slices of ``x`` (padded by k // 2 on each side of ``axis``)
    along ``axis``, in the window's order, as a ``reduce_window`` applies it: for sums the
    same bits for floats (a padded 0 changes no bits but a -0.0's sign), exact for integers."""
    n = x.shape[axis] - (k - 1)
    return functools.reduce(op, [lax.slice_in_dim(x, j, j + n, axis=axis) for j in range(k)])


def window_sum(x, k, mirror=False, own=None):
    """(H, W): the sum of ``x`` over the k x k window centred on each cell, the k cells of each
    column window first, then the k column sums of each row window, each in the window's order
    (so a float field has the bits of two separable ``reduce_window``s).  Off the lattice
    counts 0, or with ``mirror`` the edge is mirrored (zero flux).

    How (speed only; docs/performance.md, *How the stages are made fast*): the row pass is k shifted slices, which
    XLA fuses into the consumer (a (1, k) ``reduce_window`` ran 2x slower than the (k, 1)
    one).  With ``own`` (the step's fusion boundary, step.py) the column pass is k slices
    too, computed into a buffer of its own, so the row pass reads it, not k * k cells:
    XLA:CPU runs a ``reduce_window`` as scalar loops, 3-5 ns per cell at k = 11.  Without a
    boundary (``own`` None or off: off the CPU) the column pass stays a ``reduce_window``,
    since fused slices would be recomputed k times per cell."""
    r = k // 2
    mode = "symmetric" if mirror else "constant"
    if own:
        cols = own(lambda a: _slices_reduce(pad(a, ((r, r), (0, 0)), mode), k, 0), x)
    else:
        zero = np.zeros((), x.dtype)   # a constant: reverse-mode autodiff needs a known init value
        padded = pad(x, ((r, r), (0, 0)), mode) if mirror else x
        cols = lax.reduce_window(padded, zero, lax.add, (k, 1), (1, 1), "VALID" if mirror else ((r, r), (0, 0)))
    return _slices_reduce(jnp.pad(cols, ((0, 0), (r, r)), mode=mode), k, 1)   # jnp.pad: see pad


def window_count(occ, k, sliced=False, own=None):
    """(H, W) float32: number of agents in the k x k window around each cell (the cell itself included).

    Exact in any order.  By default an int32 :func:`window_sum` (``own``: its fusion
    boundary; XLA:CPU's float ``reduce_window`` ran 2x slower at k = 11).  ``sliced``
    (k * k <= 255): k shifted uint8 slices per axis (:func:`window_reduce`), for reading at a
    few cells (population.at_cells): the sums then fuse into the gather; a fused consumer of
    the whole lattice would pay them k times over."""
    if sliced and k * k <= 255:
        return window_reduce(occ.astype(jnp.uint8), k, jnp.add, 0).astype(jnp.float32)
    return window_sum(occ.astype(jnp.int32), k, own=own).astype(jnp.float32)


def window_reduce(x, k, op, fill):
    """``op`` (associative, commutative) over the k x k window around each cell of ``x``, as
    k shifted slices per axis; off the lattice counts as ``fill``.  For exact (integer) ops."""
    rows = _slices_reduce(pad(x, k // 2, fill=fill), k, 0, op)
    return _slices_reduce(rows, k, 1, op)


def diffuse(trail, damping, k=3, edge="wall", wall=None, absorption=0.0, own=None):
    """6.2: k x k mean filter at every site, then multiply by ``damping``.  ``edge="wall"``:
    beyond the lattice lies wall whose trail has decayed to 0, so trail diffusing off the edge
    is lost, as into a deep wall.  ``"mirror"``: zero flux, the total conserved at damping 1.

    ``wall`` ((H, W) bool, Geometry.absorbing) and ``absorption`` (Params.wall_absorption):
    that fraction of the trail on those px is then removed, so that at 1 such a wall is a sink
    the field does not diffuse through, however thin (Jones: 0, diffusion crosses walls).
    ``own``: the step's fusion boundary (:func:`window_sum`)."""
    out = window_sum(trail, k, edge == "mirror", own) * (damping / (k * k))
    if wall is None:
        return out
    return out * jnp.where(wall, 1.0 - absorption, 1.0)


def exposed_obstacles(obstacle, occ, threshold, k, own=None):
    """(H, W) bool: obstacle pixels with at most ``threshold`` agents in their k x k window."""
    return obstacle & (window_count(occ, k, own=own) <= threshold)


def obstacle_stimulus(geom, occ, params, step, k, box, unit="px", own=None):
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

    def local(occ, params):
        obst = geom.obstacle[ys:ye, xs:xe]
        exposed = exposed_obstacles(obst, occ[ys:ye, xs:xe], params.exposure_threshold, k, own)
        if unit == "obstacle":
            lab = geom.obstacle_label[ys:ye, xs:xe]
            # Labels are dense from 1, and the box holds every obstacle, so its area bounds them.
            bare = jnp.zeros(lab.size + 1, bool).at[lab.ravel()].max(exposed.ravel())
            exposed = obst & bare[lab]
        f = scheduled(params.obstacle_factor, params.events.obstacle_step, params.events.obstacle_factor, step)
        return jnp.where(obst, jnp.where(exposed, params.obstacle_exposed, params.obstacle_covered) * f, 0.0)

    # The box's stimulus in a buffer of its own (``own``): fused into the padded lattice add,
    # the window's row pass ran inside that pad's bounds checks (2-3 % of Fig. 7's small step).
    return pad(own(local, occ, params) if own else local(occ, params), ((ys, h - ye), (xs, w - xe)))


def active_sources(labels, active):
    """(H, W) bool: the px of the sources that ``active`` ((S,) bool, source k at index k - 1)
    marks, from ``labels`` ((H, W) int32: 0 none, k = source k).

    How (speed only; docs/performance.md, *How the stages are made fast*): ``active`` packed into 32-bit words,
    each px shifts its source's word by its label, elementwise.  XLA:CPU ran the table lookup
    ``active[labels]`` as a gather at every px, a fifth of the step at few agents.  Label 0
    (as uint32, 2**32 - 1 after the -1) and another word's labels are past the word's 32
    bits, so they read nothing."""
    lab = (labels - 1).astype(jnp.uint32)
    out = jnp.zeros(labels.shape, bool)
    for j in range(0, active.shape[0], 32):
        part = active[j:j + 32].astype(jnp.uint32)
        word = jnp.sum(part << jnp.arange(part.shape[0], dtype=jnp.uint32), dtype=jnp.uint32)  # distinct bits
        shift = lab - jnp.uint32(j)
        out = out | ((shift < 32) & ((word >> jnp.minimum(shift, 31)) & 1).astype(bool))
    return out


def project(trail, geom, occ, params, step, exposure_window, exposure_box=(), exposure_unit="px", own=None):
    """Add this step's stimuli: attractant at active sources, repellent at wall edges and obstacles.
    ``exposure_box`` (static): the box round the exposure-mode obstacles (Static.exposure_box);
    () skips them, for arenas that have none.  ``exposure_unit``: Static.exposure_unit.
    ``own``: the step's fusion boundary, for the exposure window (:func:`window_sum`)."""
    active = active_sources(params.source_labels, step < params.events.source_off)
    trail = trail + jnp.where(active, params.source_strength, 0.0)
    wall_f = scheduled(params.wall_factor, params.events.wall_step, params.events.wall_factor, step)
    trail = trail + geom.wall_edge * (params.wall_strength * wall_f)
    if not exposure_box:
        return trail
    return trail + obstacle_stimulus(geom, occ, params, step, exposure_window, exposure_box, exposure_unit, own)


def deposit(trail, entered, amount):
    """Add ``amount`` at the cells an agent moved into this step (``entered``: (H, W) bool;
    one agent per cell, so this is the per-agent deposit without a scatter)."""
    return jnp.where(entered, trail + amount, trail)
