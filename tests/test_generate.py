"""The seeded arena generator: determinism, a wall margin, two sources joined by free space,
and the maze's defining property (one route between any two cells)."""
import numpy as np
import pytest
from scipy import ndimage

from physarum_jax.model.arena import HABITABLE, SOURCE, WALL
from physarum_jax.planner.generate import KINDS, MARGIN, generate


@pytest.mark.parametrize("kind", KINDS)
def test_generated_arenas_are_seeded_walled_and_joined(kind):
    for seed in range(3):
        k = generate(kind, seed)
        assert np.array_equal(k, generate(kind, seed))
        assert (k[:MARGIN] == WALL).all() and (k[:, -MARGIN:] == WALL).all()
        assert ndimage.label(k == SOURCE, np.ones((3, 3), bool))[1] == 2
        lab, _ = ndimage.label(np.isin(k, (HABITABLE, SOURCE)))
        assert len(np.unique(lab[k == SOURCE])) == 1, "the sources lie in one free region"
    assert not np.array_equal(generate(kind, 0), generate(kind, 1))


def test_maze_is_perfect():
    """A perfect maze has no loop, so no wall is an island: every wall px is 8-joined to the
    margin (a loop in the passages would enclose one)."""
    for seed in range(4):
        k = generate("maze", seed)
        assert ndimage.label(k == WALL, np.ones((3, 3), bool))[1] == 1
        assert (k == HABITABLE).mean() > 0.4


def test_blocks_streets_are_at_least_8_px_wide():
    """The street map's free space is a union of 8 x 8 squares (no slit under 8 px), and it
    holds wall islands (blocks clear of the border) for the planner's islands option."""
    for seed in range(3):
        k = generate("blocks", seed, (200, 280))
        free = np.isin(k, (HABITABLE, SOURCE))
        opened = ndimage.binary_opening(free, np.ones((8, 8), bool))
        assert not (free & ~opened).any()
        assert ndimage.label(k == WALL, np.ones((3, 3), bool))[1] > 1, "some blocks are islands"


def test_city_is_mostly_open_ground_with_building_islands_and_4_px_gaps():
    """The old-town map: 60-90 % open ground, free space a union of 4 x 4 squares (no gap
    under 4 px), and buildings clear of the border (islands, for the planner's islands)."""
    for seed in range(3):
        k = generate("city", seed, (200, 280))
        free = np.isin(k, (HABITABLE, SOURCE))
        assert 0.6 < free.mean() < 0.9
        assert not (free & ~ndimage.binary_opening(free, np.ones((4, 4), bool))).any()
        assert ndimage.label(k == WALL, np.ones((3, 3), bool))[1] > 3, "buildings stand apart"
