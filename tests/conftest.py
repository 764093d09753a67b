"""Shared fixtures: a small two-source arena, its compiled model, and one short rollout.

CI runs the small configuration; ``PHYSARUM_FULL=1`` runs the larger matrix where tests offer one.
"""
import os

import jax
import numpy as np
import pytest

from physarum_jax.arena import HABITABLE, SOURCE, WALL, arena_from_masks
from physarum_jax.batch import run_batch
from physarum_jax.step import Model

FULL = os.environ.get("PHYSARUM_FULL") == "1"


def small_kind(h=40, w=56, pillar=True):
    k = np.full((h, w), WALL, np.uint8)
    k[3:h - 3, 3:w - 3] = HABITABLE
    if pillar:
        k[h // 3:h - 3, w // 2 - 2:w // 2 + 2] = WALL
    k[h // 2 - 1:h // 2 + 2, 6:9] = SOURCE
    k[h // 2 - 1:h // 2 + 2, w - 9:w - 6] = SOURCE
    return k


@pytest.fixture(scope="session")
def small_arena():
    return arena_from_masks(small_kind(), "small", population=1200)


@pytest.fixture(scope="session")
def small_model(small_arena):
    return Model.build(small_arena)


@pytest.fixture(scope="session")
def jstep(small_model):
    return jax.jit(small_model.step)


@pytest.fixture(scope="session")
def small_run(small_model):
    """3 seeds x 600 steps, snapshots every 100."""
    return run_batch(small_model, small_model.params(), [0, 1, 2], 600, 100, chunk_steps=300)
