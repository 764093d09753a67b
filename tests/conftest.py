"""Shared fixtures: a small two-source arena, its compiled model, and one short rollout."""
import os
import tempfile

import jax
import pytest

from physarum_jax.model.arena import arena_from_masks
from physarum_jax.model.step import Model
from physarum_jax.runs.batch import run_batch
from physarum_jax.testing import small_kind

# The suite's compiled programs go to a cache of its own, not the user's (compile_cache.py).
os.environ.setdefault("PHYSARUM_JAX_CACHE", tempfile.mkdtemp(prefix="physarum-jax-test-cache-"))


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


# In CI (``CI`` set) every extra the suite uses is installed and the benchmark maps are in the
# repository, so a skipped test (or module) is a check silently not made: it is reported as a failure.
def _fail_skips_in_ci(report):
    if os.environ.get("CI") and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = f"skipped in CI, where nothing should be: {report.longrepr}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_skips_in_ci(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_skips_in_ci(outcome.get_result())
