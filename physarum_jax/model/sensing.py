"""Sensory stage (6.1, Fig. 9b): three forward sensors FL, F, FR at +-SA and offset SO.

Positions and headings are component-major (2, C) arrays: row 0 is x (columns), row 1 is y
(rows); headings are unit vectors.  Angles are measured from +x towards +y and "left" is
heading - angle.  Rotations use the angle-addition formula with the traced SA/RA, so no
per-agent trigonometry is needed.  A sensor beyond the lattice reads 0, the trail of the wall
that the lattice edge stands for (``Static.edge = "wall"``), or the nearest edge cell
(``"mirror"``).  With ``Static.occlusion_samples`` a sensor does not see through walls: it
reads the first blocking px on its ray instead (``Static.occluders``; Jones's sensors see
through walls).
"""
import jax.numpy as jnp

from .rng import agent_bits, to_uniform


def rotate(v, cos_a, sin_a):
    """Rotate (2, C) vectors by the angle with the given cosine and sine (broadcast)."""
    return jnp.stack([v[0] * cos_a - v[1] * sin_a, v[0] * sin_a + v[1] * cos_a])


def cell_at(x, y, shape, edge="wall"):
    """Flat cell (C,) int32 holding the continuous points (x, y).  Off the lattice: H * W (a
    cell that reads 0) with ``edge="wall"``, the nearest edge cell with ``"mirror"``."""
    h, w = shape
    ix, iy = jnp.floor(x).astype(jnp.int32), jnp.floor(y).astype(jnp.int32)
    cx, cy = jnp.clip(ix, 0, w - 1), jnp.clip(iy, 0, h - 1)
    if edge == "mirror":
        return cy * w + cx
    return jnp.where((cx == ix) & (cy == iy), cy * w + cx, h * w)


def _plain(f, *args):
    return f(*args)


def sensor_cells(pos, heading, params, shape, edge="wall", clear=None, samples=0, own=_plain):
    """(3, C) int32 flat cells under the FL, F and FR sensors of each agent (see :func:`cell_at`).

    ``samples`` (static) >= 2 with ``clear`` ((H, W) bool, False where a px blocks the view):
    the ray from the agent to each sensor is sampled at ``samples - 1`` points spaced
    ``sensor_offset / samples`` apart, and the sensor reads the cell of the first blocking
    sample (or off the lattice with ``edge="wall"``), if any: the sensor sees the wall, not
    what lies behind it.
    A wall thinner than the spacing can slip between samples only where the ray crosses it
    diagonally; spacing 1 px catches every wall a px thick met straight on.

    ``own(f, *args)``: the step's fusion boundary (step.py); the ray cells and the occluded
    choice each go through it."""
    n = samples if clear is not None and samples >= 2 else 0
    rays = own(lambda p, h, prm: ray_cells(p, h, prm, shape, edge, n), pos, heading, params)
    return own(first_blocked, rays, clear) if n else rays[:, -1]


def ray_cells(pos, heading, params, shape, edge="wall", samples=0):
    """(3, max(samples, 1), C) int32: for FL, F and FR, the cells of the points ``sensor_offset
    * j / samples`` along each agent's ray, j = 1 .. samples (the last is the sensor's)."""
    sa = jnp.deg2rad(params.sensor_angle)
    c, s = jnp.cos(sa), jnp.sin(sa)
    so = params.sensor_offset
    x, y, dx, dy = pos[0], pos[1], heading[0], heading[1]
    lx, ly = dx * c + dy * s, dy * c - dx * s      # heading - SA
    rx, ry = dx * c - dy * s, dx * s + dy * c      # heading + SA
    n = max(samples, 1)
    t = [so * (j / n) for j in range(1, n)] + [so]
    return jnp.stack([jnp.stack([cell_at(x + tj * vx, y + tj * vy, shape, edge) for tj in t])
                      for vx, vy in ((lx, ly), (dx, dy), (rx, ry))])


def first_blocked(rays, clear):
    """(3, C): along each ray of :func:`ray_cells`, the first cell that is not ``clear`` (a
    cell off the lattice counts as blocking), else the sensor's own cell (the last)."""
    blocked = ~clear.reshape(-1).at[rays].get(mode="fill", fill_value=False)
    blocked = blocked.at[:, -1].set(True)
    k = jnp.argmax(blocked, axis=1)
    return jnp.take_along_axis(rays, k[:, None], axis=1)[:, 0]


def read_sensors(trail, cells):
    """(FL, F, FR), each (C,) float32: the trail at :func:`sensor_cells`."""
    flat = trail.reshape(-1)
    get = lambda c: flat.at[c].get(mode="fill", fill_value=0.0)  # noqa: E731 - off the lattice: 0
    return get(cells[0]), get(cells[1]), get(cells[2])


def turn(fl, f, fr, u_rule, u_side, params):
    """Signed rotation in units of RA: -1 left, 0 keep, +1 right.

    F strongest: keep.  F weakest: towards the stronger side (Jones's code), or, with
    probability ``random_side``, a random side (the 2010 papers); a tie picks at random.
    Otherwise turn towards the stronger side; with FL == FR keep the heading.
    """
    coin = jnp.where(u_side < 0.5, -1, 1)
    towards = jnp.where(fl > fr, -1, jnp.where(fr > fl, 1, coin))
    weakest = jnp.where(u_rule < params.random_side, coin, towards)
    other = jnp.where(fl < fr, 1, jnp.where(fr < fl, -1, 0))
    return jnp.where((f > fl) & (f > fr), 0, jnp.where((f < fl) & (f < fr), weakest, other))


def sensory_stage(*, trail, agents, params, draws, edge, own, clear=None, occlusion=0):
    """The step's sensory stage: the agents with new headings from the three sensors, the
    rule's random numbers from ``draws.rule`` and ``draws.side``.  The sensor cells and the
    uniforms go through ``own`` (the step's fusion boundary, see step.py).  ``occlusion``
    (static, Static.occlusion_samples) and ``clear`` (the px that do not block a sensor's
    view): see :func:`sensor_cells`."""
    cells = sensor_cells(agents.pos, agents.heading, params, trail.shape, edge, clear, occlusion, own)
    u_rule, u_side = own(lambda a, b, i: (to_uniform(agent_bits(a, i)), to_uniform(agent_bits(b, i))),
                         draws.rule, draws.side, agents.ids)
    return agents.replace(heading=sense(trail, cells, agents.heading, u_rule, u_side, params))


def sense(trail, cells, heading, u_rule, u_side, params):
    """New headings (2, C) float32 unit vectors after the sensory stage; ``cells`` from
    :func:`sensor_cells`."""
    fl, f, fr = read_sensors(trail, cells)
    d = turn(fl, f, fr, u_rule, u_side, params).astype(jnp.float32)
    ra = jnp.deg2rad(params.rotation_angle)
    new = rotate(heading, jnp.where(d == 0, 1.0, jnp.cos(ra)), d * jnp.sin(ra))
    # Renormalise so rounding does not accumulate over thousands of rotations.
    return new * (1.0 / jnp.sqrt(new[0] * new[0] + new[1] * new[1]))
