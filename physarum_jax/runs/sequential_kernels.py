"""The sequential engine's agent stages (reference.py) as plain loops over agents: the motor
stage, the sensory stage, division and removal.  With numba installed (``pip install -e
".[reference]"``) the same functions are compiled (``KERNELS_COMPILED``), about 50x faster;
``KERNELS_PYTHON`` runs them interpreted, and the two agree bit for bit (tests/test_reference).
"""
from __future__ import annotations

import math

import numpy as np

try:  # optional: the compiled engine
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

# The 8 neighbours (dx, dy), dy outer: the order in which an empty neighbour is chosen.
NEIGHBOURS = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)], np.int64)


def _motor(order, pos, cos_h, sin_h, u_head, heading, occ, closed, passable, trail, deposit, moved):
    """Motor stage, one agent at a time in ``order``.  A move succeeds into a passable cell of
    the lattice that is empty now (vacated earlier in this step counts as empty) and not
    ``closed``, or into the agent's own cell.  Failures take heading ``2 pi u_head``.
    Returns the number of moves made."""
    h, w = occ.shape
    made = 0
    for k in range(order.shape[0]):
        i = order[k]
        x, y = pos[i, 0], pos[i, 1]
        nx, ny = x + cos_h[i], y + sin_h[i]
        cx, cy = int(math.floor(nx)), int(math.floor(ny))
        ox, oy = int(math.floor(x)), int(math.floor(y))
        same = cx == ox and cy == oy
        if 0 <= cx < w and 0 <= cy < h and passable[cy, cx] and (same or not (occ[cy, cx] or closed[cy, cx])):
            occ[oy, ox] = False
            occ[cy, cx] = True
            pos[i, 0], pos[i, 1] = nx, ny
            trail[cy, cx] += deposit
            moved[i] = True
            made += 1
        else:
            heading[i] = 2.0 * math.pi * u_head[i]
            moved[i] = False
    return made


def _sense(pos, cos_h, sin_h, cos_sa, sin_sa, so, ra, random_side, trail, mirror, u, heading):
    """Sensory stage for every agent: FL, F, FR at heading -SA, 0, +SA and offset ``so``
    (sensors off the lattice read 0, or the nearest edge cell if ``mirror``); rotate by ``ra``.  F
    strongest: keep; F weakest: towards the stronger side, or with probability ``random_side``
    (``u[1]``) a random side (coin ``u[0]``); otherwise towards the stronger side."""
    h, w = trail.shape
    for i in range(pos.shape[0]):
        x, y, c, s = pos[i, 0], pos[i, 1], cos_h[i], sin_h[i]
        r = np.empty(3)
        for j in range(3):
            d = j - 1   # -1 left (heading - SA), 0 forward, +1 right
            dx = c * cos_sa - d * s * sin_sa if d else c
            dy = s * cos_sa + d * c * sin_sa if d else s
            ix, iy = int(math.floor(x + so * dx)), int(math.floor(y + so * dy))
            cx, cy = min(max(ix, 0), w - 1), min(max(iy, 0), h - 1)
            r[j] = trail[cy, cx] if mirror or (cx == ix and cy == iy) else 0.0
        fl, f, fr = r[0], r[1], r[2]
        coin = -1 if u[0, i] < 0.5 else 1
        if f > fl and f > fr:
            turn = 0
        elif f < fl and f < fr:
            if u[1, i] < random_side:
                turn = coin
            else:
                turn = -1 if fl > fr else (1 if fr > fl else coin)
        elif fl < fr:
            turn = 1
        elif fr < fl:
            turn = -1
        else:
            turn = 0
        heading[i] = (heading[i] + turn * ra) % (2.0 * math.pi)


def _window(occ, cx, cy, r):
    """Agents in the (2r+1)^2 window around (cx, cy), cells off the lattice counting 0."""
    h, w = occ.shape
    n = 0
    for yy in range(max(cy - r, 0), min(cy + r + 1, h)):
        for xx in range(max(cx - r, 0), min(cx + r + 1, w)):
            n += occ[yy, xx]
    return n


def _divide(order, pos, moved, occ, count_occ, passable, lo, hi, r, nb, u, child_pos, child_head):
    """Division, one parent at a time in ``order``: a parent that moved with a window count
    (of ``count_occ``: ``occ`` itself, or a copy from before the stage) in [lo, hi] puts a
    child in an empty passable neighbour chosen by ``u[0]``.  Children are written to
    ``child_pos``/``child_head``; returns their number."""
    h, w = occ.shape
    n_new = 0
    empty = np.empty((8, 2), np.int64)
    for k in range(order.shape[0]):
        i = order[k]
        if not moved[i]:
            continue
        cx, cy = int(math.floor(pos[i, 0])), int(math.floor(pos[i, 1]))
        c = _window(count_occ, cx, cy, r)
        if c < lo or c > hi:
            continue
        m = 0
        for j in range(8):
            ex, ey = cx + nb[j, 0], cy + nb[j, 1]
            if 0 <= ex < w and 0 <= ey < h and passable[ey, ex] and not occ[ey, ex]:
                empty[m, 0], empty[m, 1] = ex, ey
                m += 1
        if m == 0:
            continue
        pick = min(int(u[0, i] * m), m - 1)
        ex, ey = empty[pick, 0], empty[pick, 1]
        occ[ey, ex] = True
        child_pos[n_new, 0], child_pos[n_new, 1] = ex + u[1, i], ey + u[2, i]
        child_head[n_new] = 2.0 * math.pi * u[3, i]
        n_new += 1
    return n_new


def _remove(order, pos, occ, count_occ, lo, hi, r, keep):
    """Removal, one agent at a time in ``order``: an agent whose window count of
    ``count_occ`` (``occ`` itself: the agents removed before it no longer count) is outside
    [lo, hi] is removed."""
    for k in range(order.shape[0]):
        i = order[k]
        cx, cy = int(math.floor(pos[i, 0])), int(math.floor(pos[i, 1]))
        c = _window(count_occ, cx, cy, r)
        if c < lo or c > hi:
            keep[i] = False
            occ[cy, cx] = False


if numba is not None:
    _window_c = numba.njit(cache=True)(_window)
    KERNELS_COMPILED = {"motor": numba.njit(cache=True)(_motor), "sense": numba.njit(cache=True)(_sense)}

    # _divide and _remove call _window; compile them against the compiled one.
    def _bind(f):
        g = dict(f.__globals__, _window=_window_c)
        return numba.njit(cache=True)(type(f)(f.__code__, g, f.__name__, f.__defaults__, f.__closure__))

    KERNELS_COMPILED.update(divide=_bind(_divide), remove=_bind(_remove))
else:  # pragma: no cover
    KERNELS_COMPILED = None
KERNELS_PYTHON = {"motor": _motor, "sense": _sense, "divide": _divide, "remove": _remove}


def has_compiler() -> bool:
    return numba is not None
