"""Sensory stage (6.1, Fig. 9b): three forward sensors FL, F, FR at +-SA and offset SO.

Headings are radians measured from +x towards +y (the lattice's row axis).  "Left" is
heading - angle.  A sensor beyond the lattice reads the nearest edge cell (the edge is a wall).
"""
import jax.numpy as jnp


def sample(trail, x, y):
    """Trail value at the cells holding continuous points (x, y), clamped to the lattice."""
    h, w = trail.shape
    cx = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, w - 1)
    cy = jnp.clip(jnp.floor(y).astype(jnp.int32), 0, h - 1)
    return trail[cy, cx]


def read_sensors(trail, pos, heading, params):
    """(FL, F, FR), each (C,) float32."""
    sa = jnp.deg2rad(params.sensor_angle)
    so = params.sensor_offset

    def at(a):
        return sample(trail, pos[:, 0] + so * jnp.cos(a), pos[:, 1] + so * jnp.sin(a))

    return at(heading - sa), at(heading), at(heading + sa)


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


def sense(trail, pos, heading, u_rule, u_side, params):
    """New headings (C,) float32 radians after the sensory stage."""
    fl, f, fr = read_sensors(trail, pos, heading, params)
    d = turn(fl, f, fr, u_rule, u_side, params)
    new = heading + d.astype(jnp.float32) * jnp.deg2rad(params.rotation_angle)
    return jnp.mod(new, 2 * jnp.pi)
