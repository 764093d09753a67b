"""Hand-built sensor readings for every branch of the rotation rule."""
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.model.params import make_params
from physarum_jax.model.sensing import ray_cells, read_sensors, sense, sensor_cells, turn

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


def test_occluded_sensor_reads_the_wall_not_behind_it():
    """A one-px wall between an agent and its F sensor: with occlusion F reads the wall px,
    without it the trail behind; sensors with a clear ray read the same either way."""
    trail = np.zeros((40, 40), np.float32)
    trail[20, 27], trail[20, 24], trail[13, 20], trail[27, 20] = 9.0, -1.0, 5.0, 2.0
    passable = np.ones((40, 40), bool)
    passable[15:26, 24] = False                     # a wall column at x = 24, rows 15..25
    pos, east = jnp.array([[20.5], [20.5]], jnp.float32), jnp.array([[1.0], [0.0]])
    seen = read_sensors(jnp.asarray(trail), sensor_cells(pos, east, P, trail.shape))
    hid = read_sensors(jnp.asarray(trail), sensor_cells(pos, east, P, trail.shape, clear=jnp.asarray(passable),
                                                        samples=7))
    assert [float(v[0]) for v in seen] == [5.0, 9.0, 2.0]
    assert [float(v[0]) for v in hid] == [5.0, -1.0, 2.0]


def test_occlusion_changes_nothing_without_walls():
    """With every px passable no ray is blocked (the lattice is convex), so the sensor cells
    equal the unoccluded ones, off-lattice sensors included."""
    rng = np.random.default_rng(0)
    pos = jnp.asarray(rng.uniform(0, 30, (2, 500)), jnp.float32)
    ang = rng.uniform(0, 2 * np.pi, 500)
    heading = jnp.asarray(np.stack([np.cos(ang), np.sin(ang)]), jnp.float32)
    free = jnp.ones((30, 30), bool)
    for edge in ("wall", "mirror"):
        want = np.asarray(sensor_cells(pos, heading, P, (30, 30), edge))
        got = np.asarray(sensor_cells(pos, heading, P, (30, 30), edge, clear=free, samples=14))
        assert np.array_equal(want, got)


def test_occluded_cells_match_a_loop_over_the_ray():
    """Random walls, positions and headings: each sensor's cell is the first blocked sample
    of its ray (or the sensor's own cell), as a plain loop over the samples finds it."""
    rng = np.random.default_rng(1)
    h, w, n = 24, 30, 7
    clear = rng.random((h, w)) > 0.15
    pos = rng.uniform(-2, 32, (2, 300)).astype(np.float32)
    ang = rng.uniform(0, 2 * np.pi, 300)
    heading = np.stack([np.cos(ang), np.sin(ang)]).astype(np.float32)
    got = np.asarray(sensor_cells(jnp.asarray(pos), jnp.asarray(heading), P, (h, w), clear=jnp.asarray(clear),
                                  samples=n))
    plain = np.asarray(sensor_cells(jnp.asarray(pos), jnp.asarray(heading), P, (h, w)))
    rays = np.asarray(ray_cells(jnp.asarray(pos), jnp.asarray(heading), P, (h, w), samples=n))
    assert np.array_equal(rays[:, -1], plain)
    flat = np.append(clear.reshape(-1), False)      # cell h * w: off the lattice, blocks
    for s in range(3):
        for a in range(300):
            want = next((c for c in rays[s, :-1, a] if not flat[c]), rays[s, -1, a])
            assert got[s, a] == want
    assert (got != plain).any()
