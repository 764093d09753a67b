"""Grow mode (``plan --mode grow``): the target's chemo-attractant field, the inoculum, the
switch once the target is covered, picks, PNG islands, and bad input in one line.  The
contracts both agent modes share (a batch equals its single runs, an interrupted run resumes
bit for bit) are tested over both modes in test_plan.py and test_step.py."""
import json
import math

from PIL import Image
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.cli.main import main
from physarum_jax.errors import InputError
from physarum_jax.io import save_image
from physarum_jax.model.arena import HABITABLE, SOURCE, WALL
from physarum_jax.model.chemotaxis import FLOOR_MARGIN, division_limit, log_field, pull, steady_state
from physarum_jax.model.params import make_params
from physarum_jax.model.step import Model
from physarum_jax.planner.plan import pick_shortest


def test_corridor_field_decays_as_the_screened_equation_says():
    """In a 1-px corridor c_{i+1} / c_i tends to lambda, the root < 1 of lambda + 1/lambda =
    2 + 1/L^2, away from the corridor's ends; the log field's slope is L ln(lambda) px per px."""
    n, L = 400, 10.0
    space = np.ones((1, n), bool)
    emit = np.zeros((1, n), bool)
    emit[0, 0] = True
    c = steady_state(space, emit, L)[0]
    b = 2 + 1 / L ** 2
    lam = (b - math.sqrt(b * b - 4)) / 2
    assert np.allclose(c[51:151] / c[50:150], lam, rtol=1e-9)
    f = log_field(space, emit, L)[0]
    assert f[0] == 0.0 and np.all(np.diff(f) < 0)
    assert np.allclose(np.diff(f[50:150].astype(np.float64)), L * math.log(lam), rtol=1e-4)


def test_bent_corridor_equals_the_straight_one():
    """Walls reflect: a 1-px corridor bent round a wall is the same chain of px as a straight
    one, so its field along the corridor is the straight corridor's, bit for bit in float64;
    nothing leaks across the 1-px wall between its arms."""
    arm = 60
    space = np.zeros((3, arm), bool)
    space[0] = space[2] = True
    space[:, -1] = True                       # a U: row 0 out, the last column down, row 2 back
    emit = np.zeros_like(space)
    emit[0, 0] = True
    u = steady_state(space, emit, 8.0)
    chain = np.r_[u[0], u[1, -1], u[2, ::-1]]
    straight = steady_state(np.ones((1, chain.size), bool), np.eye(1, chain.size, dtype=bool), 8.0)[0]
    assert np.allclose(chain, straight, rtol=1e-12, atol=0)
    assert u[2, 0] < 1e-6 * u[0, 0]           # across the wall from the emitter: the far end of the U


def test_cut_off_space_reads_below_every_reached_px():
    space = np.ones((5, 20), bool)
    space[:, 10] = False                      # a wall cuts the strip in two
    emit = np.zeros_like(space)
    emit[2, 0] = True
    f = log_field(space, emit, 5.0)
    reached = f[:, :10]
    assert np.all(f[:, 11:] == reached.min() - FLOOR_MARGIN) and np.all(f[:, 10] == reached.min() - FLOOR_MARGIN)


def test_underflowing_field_is_one_input_error():
    space = np.ones((1, 4000), bool)
    emit = np.eye(1, 4000, dtype=bool)
    with pytest.raises(InputError, match="chemo_decay"):
        log_field(space, emit, 1.0)           # exp(-4000) is far below float64's range


def test_pull_and_division_switch_once_the_target_is_covered():
    p = make_params(None, {"chemo_gain": 2.0, "chemo_covered": 0.25, "division_max": 10, "grow_division_max": 20})
    assert float(pull(p, jnp.bool_(False))) == 2.0 and float(pull(p, jnp.bool_(True))) == 0.5
    assert float(division_limit(p, jnp.bool_(False))) == 20 and float(division_limit(p, jnp.bool_(True))) == 10


@pytest.fixture(scope="module")
def loop_queries(grow_queries):
    return grow_queries


def test_inoculum_fills_the_start_disc_only(loop_queries):
    _, _, arenas = loop_queries
    m = Model.build(arenas[0])
    for a in arenas:
        s = m.init(__import__("jax").random.key(0), make_params(a))
        occ = np.asarray(s.occ)
        start = (a.sources == 1) & a.passable
        assert np.array_equal(occ, start) and int(s.population) == start.sum()


def test_pick_shortest_takes_the_shortest_found_path_per_query():
    rows = [{"query": 0, "seed": s, "start": [0, 0], "goal": [5, 5], "bucket": None, "optimal_length": 10.0,
             "path_found": f, "path_length": L, "length_ratio": None if L is None else L / 10}
            for s, f, L in ((0, True, 12.0), (1, True, 10.5), (2, False, None))]
    rows.append({**rows[2], "query": 1, "seed": 0})
    picks = pick_shortest(rows)
    assert picks[0]["seed"] == 1 and picks[0]["seeds_with_path"] == 2 and picks[0]["length_ratio"] == 1.05
    assert picks[1]["path_found"] is False and picks[1]["seed"] is None


def _two_source_png(tmp_path):
    k = np.full((40, 64), HABITABLE, np.uint8)
    k[:2], k[-2:], k[:, :2], k[:, -2:] = WALL, WALL, WALL, WALL
    k[14:26, 28:36] = WALL                              # a wall island between the sources
    k[19:22, 6:9] = SOURCE
    k[19:22, 55:58] = SOURCE
    grey = np.choose(k, [0, 100, 190, 255]).astype(np.uint8)
    path = tmp_path / "two.png"
    save_image(path, Image.fromarray(grey))
    return path


@pytest.mark.slow
def test_plan_cli_grow_mode_with_picks_and_png_islands(tmp_path):
    png = _two_source_png(tmp_path)
    out = tmp_path / "plan"
    assert main(["plan", str(png), "--mode", "grow", "--seeds", "2", "--pick", "shortest", "--islands", "exposure",
                 "--max-steps", "200", "--every", "100", "--until", "steps", "--out", str(out), "--quiet"]) == 0
    picks = json.loads((out / "picks.json").read_text())
    assert len(picks) == 1 and picks[0]["seeds"] == [0, 1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["picked"]["queries"] == 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["mode"] == "grow" and manifest["islands"] == "exposure"
    rows = json.loads((out / "plans.json").read_text())
    assert all(r["steps_run"] == 200 for r in rows)


def test_wall_islands_of_a_png_become_exposure_obstacles(tmp_path):
    from physarum_jax.model.arena import OBSTACLE, load_arena, wall_islands_as_obstacles
    a = wall_islands_as_obstacles(load_arena(_two_source_png(tmp_path)))
    assert a.obstacle_mode == "exposure" and (a.kind == OBSTACLE).sum() == 12 * 8
    assert (a.kind[:2] == WALL).all()                   # the border stays wall


@pytest.mark.parametrize("flags, msg", [(["--population", "50"], "grow mode"), (["--param", "chemo_decay=0"],
                                                                               "chemo_decay")])
def test_grow_mode_bad_input_is_one_line(tmp_path, capsys, flags, msg):
    out = tmp_path / "o"
    assert main(["plan", str(_two_source_png(tmp_path)), "--mode", "grow", "--max-steps", "100", "--out", str(out),
                 "--quiet", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and not out.exists()
