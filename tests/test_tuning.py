"""ES gradient, optax tuning, seed studies, and jax.grad through the field vs finite differences."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from physarum_jax.testing import tiny_room
import pytest

from physarum_jax.gradients import record_agents, replay_field
from physarum_jax.rollout import seed_keys
from physarum_jax.studies import bootstrap_ci, seed_study, seeds_needed
from physarum_jax.tune import centred_ranks, es_gradient, load_tune_spec, Tuner


def test_es_gradient_points_downhill_on_a_quadratic():
    rng = np.random.default_rng(0)
    target = np.array([0.2, -0.5, 0.9])
    z = np.zeros(3)
    grads = []
    for _ in range(200):
        eps = rng.standard_normal((16, 3))
        cand = np.concatenate([z + 0.1 * eps, z - 0.1 * eps])
        f = ((cand - target) ** 2).sum(1)
        grads.append(np.asarray(es_gradient(jnp.asarray(f), jnp.asarray(eps), 0.1)))
    g = np.mean(grads, 0)
    true = 2 * (z - target)
    assert np.dot(g, true) / (np.linalg.norm(g) * np.linalg.norm(true)) > 0.95


def test_centred_ranks_are_tie_aware():
    assert np.allclose(centred_ranks(jnp.array([3.0, 1.0, 2.0])), [0.5, -0.5, 0.0])
    # Tied objectives share a rank; all equal carry no signal and give no ES gradient.
    assert np.allclose(centred_ranks(jnp.array([2.0, 1.0, 1.0, 3.0])), [1 / 6, -1 / 3, -1 / 3, 0.5])
    assert np.allclose(centred_ranks(jnp.ones(6)), 0.0)
    assert np.allclose(es_gradient(jnp.ones(6), jnp.ones((3, 2)), 0.1), 0.0)


def test_intervals_and_seeds_needed():
    from scipy import stats

    from physarum_jax.studies import t_interval
    # n = 2: the t-interval is wide, as it must be (a percentile bootstrap gave [600, 602]).
    m, lo, hi = t_interval([600.0, 602.0])
    assert m == 601 and abs(lo - (601 - stats.t.ppf(0.975, 1))) < 1e-9 and lo < 589 and hi > 613
    x = np.random.default_rng(1).normal(10, 2, 400)
    mean, lo, hi = t_interval(x)
    _, blo, bhi = bootstrap_ci(x)
    assert lo < 10 < hi and abs((hi - lo) - 2 * 1.966 * x.std(ddof=1) / 20) < 0.01
    assert abs((bhi - blo) - (hi - lo)) < 0.05 * (hi - lo)          # BCa agrees at n = 400
    n = seeds_needed(x, 0.4)
    sd = x.std(ddof=1)
    assert 2 * stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n) <= 0.4 < 2 * stats.t.ppf(0.975, n - 2) * sd / np.sqrt(n - 1)
    rows = seed_study({"seed": np.arange(400.0), "m": x}, metrics=["m"], width=0.4)
    assert rows[0]["n"] == 400 and rows[0]["seeds_needed"] == n and rows[0]["ci_lo"] == lo


def test_field_gradient_matches_finite_differences(small_model):
    st = small_model.init(jax.random.key(0))
    _, rk = seed_keys(0)
    final, (occ, entered) = jax.jit(lambda s: record_agents(small_model, s, rk, 30))(st)
    trail0 = st.trail

    def loss(vec, p):
        p = dataclasses.replace(p, deposit=vec[0], source_strength=vec[1], damping=vec[2])
        tr = replay_field(p, small_model, trail0, st.t, occ, entered)
        return jnp.mean(tr ** 2)

    p = st.params
    # Replaying with the run's own params reproduces the run's field exactly.
    assert np.array_equal(np.asarray(replay_field(p, small_model, trail0, st.t, occ, entered)),
                          np.asarray(final.trail))
    v = jnp.array([5.0, 6.375, 0.9])
    g = np.asarray(jax.jit(jax.grad(loss))(v, p))
    f = jax.jit(loss)
    for i, h in enumerate((0.05, 0.05, 1e-3)):
        e = np.zeros(3, np.float32)
        e[i] = h
        fd = (float(f(v + e, p)) - float(f(v - e, p))) / (2 * h)
        assert abs(g[i] - fd) <= 2e-2 * abs(fd), (i, g[i], fd)


def test_tune_one_generation(tmp_path):
    tiny_room(tmp_path, population=500, name="t")
    (tmp_path / "spec.toml").write_text("""
arena = "t.png"
steps = 100
generations = 2
pairs = 2
heldout_seeds = 2
[tune]
sensor_offset = { init = 7.0, lo = 3.0, hi = 12.0 }
""")
    tuner = Tuner(load_tune_spec(tmp_path / "spec.toml"))
    tuned, hist = tuner.run(progress=False)
    assert len(hist) == 2 and all(np.isfinite(r["mean_objective"]) and r["best_objective"] <= r["mean_objective"]
                                  for r in hist)
    held = tuner.heldout(tuned)
    assert set(held) == {"defaults", "tuned"} and len(held["tuned"]["objective"]) == 2
    # On a flat objective (every candidate scores the same) the parameters do not move.
    tuner.objective = lambda dicts, seeds, frames=False: (np.ones(len(dicts)), None)
    flat, _ = tuner.run(progress=False)
    assert abs(flat["sensor_offset"] - 7.0) < 1e-5
    # On a smooth objective with an interior minimum at 9.5 the tuner moves towards it.
    tuner.objective = lambda dicts, seeds, frames=False: (
        np.array([(d["sensor_offset"] - 9.5) ** 2 for d in dicts]), None)
    tuner.spec = {**tuner.spec, "generations": 6}
    moved, hist = tuner.run(progress=False)
    assert abs(moved["sensor_offset"] - 9.5) < abs(7.0 - 9.5), moved
    assert hist[-1]["mean_objective"] < hist[0]["mean_objective"]


def test_tune_spec_errors(tmp_path):
    from physarum_jax.errors import InputError
    tiny_room(tmp_path, population=300, name="x")    # the arena exists, so the check named is reached
    (tmp_path / "s.toml").write_text("arena = 'x.png'\nsteps = 10\n[tune]\ndivision_interval = { lo = 1, hi = 2 }\n")
    with pytest.raises(InputError, match="not a continuous"):
        load_tune_spec(tmp_path / "s.toml")


@pytest.mark.parametrize("line, match", [
    ("penalty = -5.0", "must be >= 0.0, got -5.0 at penalty"), ("penalty = nan", "must be finite, got nan at penalty"),
    ("seed = -1", "must be >= 0, got -1 at seed"), ("seed = 1.5", "must be an integer, got 1.5 at seed"),
    ("seeds = true", "must be an integer, got True at seeds"), ("heldout_seeds = 'x'", "must be an integer, got 'x' at heldout_seeds"),
    ("sigma = 0", "must be >= 1e-09, got 0.0 at sigma"), ("generations = 0", "must be >= 1, got 0 at generations"),
    ("population = -3", "must be >= 1, got -3 at population"), ("params = 3", "must be a table { ... }, got 3 at [params]"),
])
def test_tune_spec_values_are_checked(tmp_path, line, match):
    from physarum_jax.errors import InputError
    tiny_room(tmp_path, population=300, name="x")
    (tmp_path / "s.toml").write_text(f"arena = 'x.png'\nsteps = 10\n{line}\n[tune]\nsensor_offset = {{ lo = 3, hi = 9 }}\n")
    with pytest.raises(InputError) as e:
        load_tune_spec(tmp_path / "s.toml")
    assert str(e.value) == f"{tmp_path / 's.toml'}: {match}"


def test_tune_refuses_a_one_source_arena_before_any_work(tmp_path):
    from PIL import Image

    from physarum_jax.errors import InputError
    from physarum_jax.testing import GREY_HABITABLE, GREY_SOURCE, GREY_WALL
    g = np.full((30, 44), GREY_WALL, np.uint8)
    g[2:-2, 2:-2] = GREY_HABITABLE
    g[14:16, 5:7] = GREY_SOURCE
    Image.fromarray(g).save(tmp_path / "one.png")
    (tmp_path / "s.toml").write_text("arena = 'one.png'\nsteps = 10\n[tune]\nsensor_offset = { lo = 3, hi = 9 }\n")
    with pytest.raises(InputError, match="has 1 source; tuning needs two"):
        Tuner(load_tune_spec(tmp_path / "s.toml"))
