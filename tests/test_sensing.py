"""Hand-built sensor readings for every branch of the rotation rule."""
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.params import make_params
from physarum_jax.sensing import read_sensors, sense, sensor_cells, turn

P = make_params()


@pytest.mark.parametrize("fl, f, fr, want", [
    (1, 5, 2, 0),     # F strongest: keep
    (3, 1, 2, -1),    # F weakest: towards the stronger side (left)
    (2, 1, 3, 1),     # F weakest: towards the stronger side (right)
    (1, 2, 3, 1),     # FL < FR otherwise: right
    (3, 2, 1, -1),    # FR < FL: left
    (2, 2, 2, 0),     # all equal: keep
    (2, 3, 3, 1),     # F ties FR: not strictly strongest; FL < FR, so right
])
def test_turn_rule(fl, f, fr, want):
    d = int(turn(jnp.float32(fl), jnp.float32(f), jnp.float32(fr), jnp.float32(0.9), jnp.float32(0.2), P))
    assert d == want


def test_weakest_tie_and_random_side():
    # F weakest with FL == FR: random side from u_side.
    assert int(turn(1.0, 0.0, 1.0, 0.9, 0.2, P)) == -1
    assert int(turn(1.0, 0.0, 1.0, 0.9, 0.7, P)) == 1
    # random_side = 1 (the 2010 papers): side from the coin even when FR is stronger.
    p1 = P.__class__(**{**P.__dict__, "random_side": jnp.float32(1.0)})
    assert int(turn(1.0, 0.0, 5.0, 0.5, 0.2, p1)) == -1
    assert int(turn(1.0, 0.0, 5.0, 0.5, 0.7, p1)) == 1


def test_sensor_positions_and_rotation():
    trail = np.zeros((40, 40), np.float32)
    # agent at (20.5, 20.5) heading +x: F at (27.5, 20.5), FL (heading-90 deg) at (20.5, 13.5), FR at (20.5, 27.5)
    trail[20, 27] = 1.0
    trail[13, 20] = 5.0
    trail[27, 20] = 2.0
    pos = jnp.array([[20.5], [20.5]], jnp.float32)
    east = jnp.array([[1.0], [0.0]])
    cells = sensor_cells(pos, east, P, trail.shape)
    fl, f, fr = read_sensors(jnp.asarray(trail), cells)
    assert (float(fl[0]), float(f[0]), float(fr[0])) == (5.0, 1.0, 2.0)
    h = np.asarray(sense(jnp.asarray(trail), cells, east, jnp.ones(1) * 0.9, jnp.zeros(1), P))[:, 0]
    assert np.allclose(h, [np.cos(-np.pi / 4), np.sin(-np.pi / 4)], atol=1e-6)   # rotated left by RA


def test_sensor_off_lattice_reads_wall_or_edge():
    """Beyond the lattice a sensor reads the wall's 0 (edge="wall"), or the edge cell ("mirror")."""
    trail = jnp.arange(1, 101, dtype=jnp.float32).reshape(10, 10)
    pos, east = jnp.array([[9.5], [5.5]]), jnp.array([[1.0], [0.0]])
    for edge, want in (("wall", 0.0), ("mirror", float(trail[5, 9]))):
        fl, f, fr = read_sensors(trail, sensor_cells(pos, east, P, trail.shape, edge))
        assert float(f[0]) == want
    # On the lattice both read the same cell.
    pos = jnp.array([[1.5], [5.5]])
    assert float(read_sensors(trail, sensor_cells(pos, east, P, trail.shape))[1][0]) == float(trail[5, 8])
