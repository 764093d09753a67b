"""Shared fixtures: a small two-source arena, its compiled model, and one short rollout."""
import os
import tempfile

import jax
import numpy as np
import pytest

from physarum_jax.model.arena import arena_from_masks
from physarum_jax.model.step import Model
from physarum_jax.runs.batch import run_batch
from physarum_jax.testing import small_kind

# The suite's compiled programs go to a cache of its own, not the user's (compile_cache.py).
os.environ.setdefault("PHYSARUM_JAX_CACHE", tempfile.mkdtemp(prefix="physarum-jax-test-cache-"))


def loop_map(folder):
    """A small generated maze with loops (planner.generate) as a Moving AI map, and two queries
    on it, end to end across and down."""
    from physarum_jax.model.arena import HABITABLE, SOURCE
    from physarum_jax.planner.generate import generate
    from physarum_jax.planner.plan import Query
    k = generate("loops", 3, (96, 112))
    free = np.isin(k, (HABITABLE, SOURCE))
    path = folder / "loops.map"
    path.write_text(f"type octile\nheight {free.shape[0]}\nwidth {free.shape[1]}\nmap\n"
                    + "\n".join("".join("." if v else "@" for v in row) for row in free) + "\n")
    ys, xs = np.nonzero(free)
    left, right = np.argmin(xs + 0.01 * ys), np.argmax(xs - 0.01 * ys)
    top, bottom = np.argmin(ys - 0.01 * xs), np.argmax(ys + 0.01 * xs)
    pts = [(int(xs[i]), int(ys[i])) for i in (left, right, top, bottom)]
    return path, [Query(pts[0], pts[1]), Query(pts[2], pts[3])]


@pytest.fixture(scope="session")
def grow_queries(tmp_path_factory):
    """(map, queries, grow-mode arenas) on the loop map."""
    from physarum_jax.planner.plan import grow_arenas, query_arenas
    path, queries = loop_map(tmp_path_factory.mktemp("grow"))
    return path, queries, grow_arenas(query_arenas(path, queries, 3))


@pytest.fixture(scope="session", params=["shrink", "grow"])
def mode_queries(request, grow_queries):
    """(mode, queries, arenas) of two point queries in each agent mode: the paper's filled blob
    on Moving AI's arena.map, and grow mode on the loop map."""
    from pathlib import Path

    from physarum_jax.planner.plan import Query, query_arenas
    if request.param == "grow":
        return ("grow", *grow_queries[1:])
    q = [Query((1, 11), (44, 25)), Query((1, 39), (47, 14))]
    return "shrink", q, query_arenas(Path(__file__).parent / "data" / "arena.map", q, 3)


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
