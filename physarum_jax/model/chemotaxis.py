"""The target's long-range chemo-attractant (grow mode, ``plan --mode grow``).

Adamatzky (IEEE Trans. NanoBioscience 11(2), 2012; arXiv:1108.4956) grows a plasmodium from
the start of a maze along the gradient of a chemo-attractant that diffuses from the target
through the maze's channels.  Here that attractant is the steady state of screened diffusion
from the target disc through free space: on every free px ``i``

    sum_j (c_j - c_i) - c_i / L**2 + s_i = 0,

the sum over the 4 neighbours ``j`` that are free (walls and obstacles reflect: no flux
crosses them), ``s_i = 1`` on the emitting source's px and ``L`` the decay length
(``Params.chemo_decay``, px).  In a corridor ``c`` falls by ``exp(-1/L)`` per px, so across a
maze it spans hundreds of decades: it is solved in float64 (a sparse LU of an M-matrix, whose
substitutions add terms of one sign, so tiny values keep their relative accuracy) and handed
to the agents as ``L * ln(c / max c)``, in px: about minus the distance along the field's
descent, with the same slope near the target and far from it.  The raw field's pull,
``exp(-d / L) / L``, would vanish far from the target (and underflow float32).

The agents sense ``trail + chemo_gain * field`` while the target is uncovered
(:func:`pull`); the field is not diffused as trail, so the stored trail stays the agents' own.
"""
from __future__ import annotations

import dataclasses
import functools

import jax.numpy as jnp
import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.linalg import splu

from ..digest import array_sha256
from ..errors import InputError

FLOOR_MARGIN = 16.0   # ours: px below the field's least free value read at walls and obstacles


def _laplacian_index(space):
    """(index (H, W) int64, -1 off ``space``; n) for the px of ``space``."""
    idx = -np.ones(space.shape, np.int64)
    n = int(space.sum())
    idx[space] = np.arange(n)
    return idx, n


@functools.lru_cache(maxsize=8)
def _factor(key, space_bytes, shape, decay):
    """The LU factors of the screened Laplacian on one free space (``key``: its digest; the
    queries of a map share it)."""
    space = np.frombuffer(space_bytes, bool).reshape(shape)
    idx, n = _laplacian_index(space)
    rows, cols = [], []
    for dy, dx in ((0, 1), (1, 0)):
        a = idx[: shape[0] - dy, : shape[1] - dx]
        b = idx[dy:, dx:]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    adj = sparse.coo_matrix((np.ones(2 * r.size), (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsc()
    degree = np.asarray(adj.sum(axis=1)).ravel()
    a = sparse.diags(degree + 1.0 / decay ** 2) - adj
    return splu(a.tocsc()), idx


def steady_state(space, emitter, decay):
    """(H, W) float64 steady state ``c`` of screened diffusion (module doc) on ``space`` ((H, W)
    bool, where the attractant diffuses) from the px of ``emitter`` ((H, W) bool), with decay
    length ``decay`` px; 0 off ``space``."""
    space = np.ascontiguousarray(space, bool)
    lu, idx = _factor(array_sha256(space), space.tobytes(), space.shape, float(decay))
    s = emitter[space].astype(np.float64)
    out = np.zeros(space.shape)
    out[space] = lu.solve(s)
    return out


def log_field(space, emitter, decay, where="chemo_decay"):
    """See :func:`_log_field`; cached by content, since a query's parameters are made more than
    once (checked before any output is written, then run)."""
    space, emitter = np.ascontiguousarray(space, bool), np.ascontiguousarray(emitter, bool)
    return _log_field_cached(array_sha256(space, emitter), space.tobytes(), emitter.tobytes(), space.shape,
                             float(decay), where).copy()


@functools.lru_cache(maxsize=64)
def _log_field_cached(key, space_bytes, emitter_bytes, shape, decay, where):
    space = np.frombuffer(space_bytes, bool).reshape(shape)
    emitter = np.frombuffer(emitter_bytes, bool).reshape(shape)
    return _log_field(space, emitter, decay, where)


def _log_field(space, emitter, decay, where):
    """(H, W) float32, px: ``decay * ln(c / max c)`` of :func:`steady_state` on the free px the
    emitter reaches, and FLOOR_MARGIN px below its least value elsewhere (walls, obstacles,
    free px cut off from the target), so that a sensor on a wall reads less than any free px.
    A field that underflows float64 on a reached px is an InputError naming ``where``."""
    space = np.asarray(space, bool)
    emitter = np.asarray(emitter, bool) & space
    if not emitter.any():
        raise InputError(where, "the emitting source has no free px")
    c = steady_state(space, emitter, decay)
    lab, _ = ndimage.label(space)   # 4-connected, as the diffusion's neighbours
    reached = np.isin(lab, np.unique(lab[emitter]))
    if not (c[reached] > np.finfo(np.float64).tiny).all():
        raise InputError(where, f"decay length {decay:g} px is too short for this arena: the attractant "
                                "falls below float64's range before it reaches every free px; use a larger "
                                "--param chemo_decay")
    f = np.full(space.shape, 0.0)
    f[reached] = decay * (np.log(c[reached]) - np.log(c[reached].max()))
    f[~reached] = f[reached].min() - FLOOR_MARGIN
    return f.astype(np.float32)


def covered(occ, labels, source):
    """() bool: an agent stands on a px of source ``source`` (1-based; static)."""
    return jnp.any(occ & (labels == source))


def pull(params, target_covered):
    """() float32, units per px of field: the weight of the field in what the agents sense,
    ``chemo_gain`` while the target is uncovered and ``chemo_gain * chemo_covered`` once the
    blob covers it (the blob consumes the attractant at its source, so growth gives way to
    adaptation)."""
    return params.chemo_gain * jnp.where(target_covered, params.chemo_covered, 1.0)


def division_limit(params, target_covered):
    """() float32: the division range's upper end, ``grow_division_max`` while the target is
    uncovered (the front must outgrow the tail leaving the start) and ``division_max`` after."""
    return jnp.where(target_covered, params.division_max, params.grow_division_max)


@dataclasses.dataclass(frozen=True)
class Growth:
    """Grow mode's part of the step, in one place: the blob starts in the start's disc
    (source 1), senses the target's field while the target (``source``, 1-based) is uncovered,
    and divides up to ``grow_division_max`` until then.  :data:`FILLED` is the paper's blob."""

    source: int

    def seeded_cells(self, labels, geom):
        """(H, W) bool: the cells the initial blob is scattered over."""
        return (labels == 1) & geom.passable

    def target_covered(self, occ, params):
        """() bool, read at the start of a step: an agent stands on the target."""
        return covered(occ, params.source_labels, self.source)

    def sensed(self, trail, params, target_covered):
        """What the sensors read: the trail plus the weighted field (:func:`pull`)."""
        return trail + pull(params, target_covered) * params.target_field

    def adapting(self, params, target_covered):
        """The parameters of the adaptation stage: the division range of :func:`division_limit`."""
        return dataclasses.replace(params, division_max=division_limit(params, target_covered))


@dataclasses.dataclass(frozen=True)
class Filled:
    """The paper's blob: it fills the coverable cells, senses the trail alone, adapts as Jones's."""

    def seeded_cells(self, labels, geom):
        return geom.coverable

    def target_covered(self, occ, params):
        return None

    def sensed(self, trail, params, target_covered):
        return trail

    def adapting(self, params, target_covered):
        return params


FILLED = Filled()


def mode_of(source: int):
    """The step's blob for ``Static.chemotaxis_source``: :class:`Growth` from ``source``, or
    :data:`FILLED` where it is 0."""
    return Growth(source) if source else FILLED
