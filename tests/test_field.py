"""Field: diffusion (mass, decay), window counts, projection and exposure gating."""
import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from physarum_jax.model import field
from physarum_jax.model.arena import HABITABLE, OBSTACLE, SOURCE, WALL, arena_from_masks
from physarum_jax.model.params import make_params
from physarum_jax.model.state import make_geometry


def test_diffusion_edge_mirror_conserves_wall_absorbs():
    x = np.random.default_rng(0).uniform(0, 10, (23, 31)).astype(np.float32)
    x[0, 0] = 500.0
    # Mirrored edge: nothing leaks off the lattice.
    y = np.asarray(field.diffuse(jnp.asarray(x), 1.0, edge="mirror"))
    assert np.isclose(y.sum(), x.sum(), rtol=1e-5)
    # Edge as wall: what diffuses off the lattice is lost: the corner keeps 4/9 of its own
    # 3x3 share, exactly what scipy's zero-padded mean filter gives.
    y = np.asarray(field.diffuse(jnp.asarray(x), 1.0))
    ref = ndimage.uniform_filter(x.astype(float), 3, mode="constant")
    assert np.allclose(y, ref, rtol=1e-5) and y.sum() < x.sum()
    lost = x.sum() - y.sum()
    edge_mass = ref.sum() - x.sum()
    assert np.isclose(-edge_mass, lost, rtol=1e-4)


def test_diffusion_decays_exactly_by_damping_in_interior():
    x = np.full((12, 12), 3.0, np.float32)
    y = np.asarray(field.diffuse(jnp.asarray(x), jnp.float32(0.9), edge="mirror"))
    assert np.allclose(y, 3.0 * 0.9, rtol=1e-6)
    y = np.asarray(field.diffuse(jnp.asarray(x), jnp.float32(0.9)))
    assert np.allclose(y[1:-1, 1:-1], 3.0 * 0.9, rtol=1e-6) and np.allclose(y[0, 1:-1], 3.0 * 0.9 * 6 / 9)
    z = np.zeros((15, 15), np.float32)
    z[7, 7] = 9.0
    w = np.asarray(field.diffuse(jnp.asarray(z), 0.9))
    assert np.allclose(w[6:9, 6:9], 0.9) and w.sum() == np.float32(w[6:9, 6:9].sum())


def _boundaries():
    """``own`` as the step passes it: none, off, on (step.fusion_boundary)."""
    from physarum_jax.model.step import fusion_boundary
    return [None, fusion_boundary(jnp.int32(1), False), fusion_boundary(jnp.int32(1), True)]


@pytest.mark.parametrize("own", _boundaries(), ids=["none", "off", "on"])
def test_window_count_matches_scipy(own):
    occ = np.random.default_rng(1).random((30, 40)) < 0.4
    for k in (3, 9, 11):
        ref = ndimage.correlate(occ.astype(int), np.ones((k, k), int), mode="constant")
        assert np.array_equal(np.asarray(field.window_count(jnp.asarray(occ), k, own=own)), ref)


def _obstacle_arena():
    k = np.full((30, 30), HABITABLE, np.uint8)
    k[0, :] = WALL
    k[10:15, 10:15] = OBSTACLE
    k[25, 25] = SOURCE
    return arena_from_masks(k, population=10)


BOX = (10, 15, 10, 15)   # the obstacle's box in _obstacle_arena (state.obstacle_box)


def test_obstacle_box_and_cropped_counts_are_exact():
    from physarum_jax.model.state import obstacle_box
    arena = _obstacle_arena()
    assert obstacle_box(arena.obstacle) == BOX and obstacle_box(np.zeros((4, 4), bool)) == ()
    # The cropped exposure count equals the count over the whole lattice, obstacle px by px,
    # also for a box at the lattice's corner.
    rng = np.random.default_rng(0)
    geom = make_geometry(arena)
    p = make_params(arena, {"exposure_threshold": 2.0})
    for box, obst in ((BOX, np.asarray(geom.obstacle)), ((0, 4, 26, 30), None)):
        if obst is None:
            obst = np.zeros((30, 30), bool)
            obst[0:4, 26:30] = True
        g = dataclasses.replace(geom, obstacle=jnp.asarray(obst))
        for _ in range(5):
            occ = jnp.asarray(rng.random((30, 30)) < 0.05)
            full = field.exposed_obstacles(g.obstacle, occ, p.exposure_threshold, 11)
            want = jnp.where(
                g.obstacle, jnp.where(full, p.obstacle_exposed, p.obstacle_covered) * p.obstacle_factor, 0.0
            )
            got = field.obstacle_stimulus(g, occ, p, 1, 11, box)
            assert np.array_equal(np.asarray(got), np.asarray(want))


def test_exposure_gating():
    arena = _obstacle_arena()
    geom = make_geometry(arena)
    p = make_params(arena)
    occ = np.zeros((30, 30), bool)
    occ[12, 12] = True                       # one agent on the obstacle's middle
    trail = field.project(jnp.zeros((30, 30)), geom, jnp.asarray(occ), p, 1, 11, BOX)
    t = np.asarray(trail)
    # every obstacle px has the agent within its 11x11 window: all covered
    assert np.allclose(t[10:15, 10:15], -0.006375)
    occ[:] = False
    occ[12, 1] = True                        # 9 columns left of the obstacle's left edge (x=10)
    t = np.asarray(field.project(jnp.zeros((30, 30)), geom, jnp.asarray(occ), p, 1, 11, BOX))
    covered = t[10:15, 10:15] > -1
    # px with x - 1 <= 5 (x <= 6) would be covered; the obstacle starts at x=10: all exposed
    assert not covered.any() and np.allclose(t[10:15, 10:15], -6.375)
    occ[12, 5] = True                        # within 5 columns of x=10
    t = np.asarray(field.project(jnp.zeros((30, 30)), geom, jnp.asarray(occ), p, 1, 11, BOX))
    assert np.allclose(t[10:15, 10], -0.006375) and np.allclose(t[10:15, 11:15], -6.375)
    assert t[25, 25] == np.float32(6.375) and t[0, 0] == 0   # wall repellent off by default


def test_schedule_switches_sources_and_repellent():
    arena = _obstacle_arena()
    arena = dataclasses.replace(arena, events=({"step": 5, "remove_sources": [1], "wall_repellent": 2.0},))
    geom = make_geometry(arena)
    p = make_params(arena)
    occ = jnp.ones((30, 30), bool)
    before = np.asarray(field.project(jnp.zeros((30, 30)), geom, occ, p, 4, 11, BOX))
    after = np.asarray(field.project(jnp.zeros((30, 30)), geom, occ, p, 5, 11, BOX))
    assert before[25, 25] == np.float32(6.375) and after[25, 25] == 0
    assert before[0, 5] == 0 and after[0, 5] == np.float32(-6.375 * 2.0)


def test_wall_absorption_stops_diffusion_through_a_thin_wall_but_not_round_an_island():
    """wall_absorption = 1 makes walls joined to the lattice edge field sinks: trail no longer
    crosses a one-px wall; a wall island (not joined to the edge) keeps Jones's diffusion."""
    from physarum_jax.model.state import border_walls
    wall = np.zeros((20, 30), bool)
    wall[:, 15] = True                       # a one-px wall from edge to edge
    wall[8:11, 5:8] = True                   # an island
    assert border_walls(wall)[:, 15].all() and not border_walls(wall)[8:11, 5:8].any()
    x = np.zeros((20, 30), np.float32)
    x[10, 14] = 100.0                        # trail beside the wall
    run = lambda a: _diffuse_n(x, wall, a, 6)   # noqa: E731
    assert run(0.0)[:, 16:].sum() > 0 and run(1.0)[:, 16:].sum() == 0
    y = np.zeros((20, 30), np.float32)
    y[9, 4] = 100.0                          # beside the island: its trail enters the island
    assert _diffuse_n(y, wall, 1.0, 3)[8:11, 5:8].sum() > 0


def _diffuse_n(x, wall, absorption, n):
    from physarum_jax.model.state import border_walls
    t = jnp.asarray(x)
    for _ in range(n):
        t = field.diffuse(t, jnp.float32(0.9), 3, "wall", jnp.asarray(border_walls(wall)), jnp.float32(absorption))
    return np.asarray(t)


@pytest.mark.parametrize("k", [3, 9, 11, 17])
def test_sliced_windows_equal_reduce_window(k):
    """The shifted-slice window sums and minima (read at few agents) equal the lattice
    ``reduce_window`` ones exactly, off-lattice cells included (17: past uint8, the fallback)."""
    from physarum_jax.model.population import at_cells, counts_at, window_min
    rng = np.random.default_rng(k)
    occ = jnp.asarray(rng.random((23, 31)) < 0.6)
    assert np.array_equal(np.asarray(field.window_count(occ, k, sliced=True)), np.asarray(field.window_count(occ, k)))
    grid = jnp.asarray(rng.integers(0, 2 ** 32, (23, 31), dtype=np.uint64).astype(np.uint32))
    assert np.array_equal(np.asarray(window_min(grid, k, sliced=True)), np.asarray(window_min(grid, k)))
    few, many = (jnp.asarray(rng.integers(0, 23 * 31, n).astype(np.int32)) for n in (20, 400))
    for cells in (few, many):   # one of each branch of at_cells
        ref = np.asarray(field.window_count(occ, k)).reshape(-1)[np.asarray(cells)]
        assert np.array_equal(np.asarray(counts_at(occ, cells, k)), ref)
        least = at_cells(lambda g: window_min(g, k), lambda g: window_min(g, k, sliced=True), grid, cells)
        assert np.array_equal(np.asarray(least), np.asarray(window_min(grid, k)).reshape(-1)[np.asarray(cells)])


def test_obstacle_exposure_unit_exposes_a_whole_obstacle_once_any_px_is_bare():
    # Two obstacles: A (x 10-14) with one agent on its left column only, B (x 22-24) bare.
    kind = np.full((30, 30), HABITABLE, np.uint8)
    kind[10:15, 10:15] = OBSTACLE
    kind[10:15, 22:25] = OBSTACLE
    kind[25, 25] = SOURCE
    arena = arena_from_masks(kind, population=10)
    geom = make_geometry(arena)
    p = make_params(arena)
    box = (10, 15, 10, 25)
    occ = np.zeros((30, 30), bool)
    occ[12, 7] = True              # covers A's px with x <= 12 (11x11 window: |dx| <= 5), not B
    per_px = np.asarray(field.obstacle_stimulus(geom, jnp.asarray(occ), p, 1, 11, box, "px"))
    whole = np.asarray(field.obstacle_stimulus(geom, jnp.asarray(occ), p, 1, 11, box, "obstacle"))
    assert np.allclose(per_px[10:15, 10:13], -0.006375)     # per px: A covered within reach
    assert np.allclose(per_px[10:15, 13:15], -6.375) and np.allclose(per_px[10:15, 22:25], -6.375)
    assert np.allclose(whole[10:15, 10:15], -6.375)          # one bare px of A exposes all of A
    assert np.allclose(whole[10:15, 22:25], -6.375)
    occ[12, 13] = True             # now every px of A is covered: A stays covered as a whole
    whole = np.asarray(field.obstacle_stimulus(geom, jnp.asarray(occ), p, 1, 11, box, "obstacle"))
    assert np.allclose(whole[10:15, 10:15], -0.006375) and np.allclose(whole[10:15, 22:25], -6.375)
    assert (whole == 0)[~np.asarray(geom.obstacle)].all()


def _reduce_window_sum(x, k, mirror):
    """The diffusion's window sum as two separable reduce_windows (the reference for window_sum)."""
    from jax import lax
    r, zero = k // 2, np.float32(0)
    if mirror:
        x = jnp.pad(x, r, mode="symmetric")
        rows = lax.reduce_window(x, zero, lax.add, (k, 1), (1, 1), "VALID")
        return lax.reduce_window(rows, zero, lax.add, (1, k), (1, 1), "VALID")
    rows = lax.reduce_window(x, zero, lax.add, (k, 1), (1, 1), ((r, r), (0, 0)))
    return lax.reduce_window(rows, zero, lax.add, (1, k), (1, 1), ((0, 0), (r, r)))


@pytest.mark.parametrize("own", _boundaries(), ids=["none", "off", "on"])
@pytest.mark.parametrize("edge", ["wall", "mirror"])
def test_diffusion_window_sum_equals_reduce_window_bit_for_bit(edge, own):
    # diffuse's row pass is shifted slices, and with a fusion boundary its column pass too;
    # the float adds run in the window's order, as reduce_window's do, so the field's bits
    # are those of two reduce_windows whichever pass the step takes.
    rng = np.random.default_rng(1)
    x = (rng.standard_normal((37, 53)) * 10.0 ** rng.uniform(-30, 3, (37, 53))).astype(np.float32)
    x[rng.random(x.shape) < 0.3] = 0.0
    for k in (3, 5):
        want = _reduce_window_sum(jnp.asarray(x), k, edge == "mirror") * (0.9 / (k * k))
        got = field.diffuse(jnp.asarray(x), 0.9, k, edge, own=own)
        assert np.asarray(want).tobytes() == np.asarray(got).tobytes()


@pytest.mark.parametrize("mode", ["constant", "symmetric"])
def test_pad_by_concatenation_equals_numpy_pad(mode):
    """field.pad (a concatenation of parts) equals np.pad for every side width, dtype and fill."""
    rng = np.random.default_rng(3)
    for dtype, fill in ((np.float32, 0), (np.uint32, 2 ** 32 - 1), (np.bool_, False), (np.uint8, 0)):
        x = rng.integers(0, 200, (6, 9)).astype(dtype)
        for widths in (
            1,
            4,
            ((2, 0), (0, 3)),
            ((0, 0), (5, 5)),
            ((6, 6), (1, 2)),
            ((0, 0), (0, 0)),
            ((8, 13), (0, 11)),
        ):
            want = (np.pad(x, widths, mode="symmetric") if mode == "symmetric"
                    else np.pad(x, widths, constant_values=fill))
            got = np.asarray(field.pad(jnp.asarray(x), widths, mode, fill))
            assert got.dtype == x.dtype and np.array_equal(got, want), (dtype, widths)


@pytest.mark.parametrize("n_sources", [1, 5, 31, 32, 33, 64, 70])
def test_active_sources_equals_the_table_lookup(n_sources):
    """The packed-word test of each px's source equals ``[False, *active][labels]``, across
    word boundaries (sources 32 and 33 lie in different words)."""
    rng = np.random.default_rng(n_sources)
    labels = rng.integers(0, n_sources + 1, (17, 23)).astype(np.int32)
    for active in (rng.random(n_sources) < 0.5, np.ones(n_sources, bool), np.zeros(n_sources, bool)):
        want = np.concatenate([[False], active])[labels]
        got = np.asarray(field.active_sources(jnp.asarray(labels), jnp.asarray(active)))
        assert np.array_equal(got, want)
