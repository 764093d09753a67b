"""Tuning with evosax strategies, the tuning objective, seed studies, and jax.grad through the
field vs finite differences."""
import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.model.gradients import record_agents, replay_field
from physarum_jax.runs.rollout import seed_keys
from physarum_jax.studies.tune import STRATEGIES, Tuner, load_tune_spec
from physarum_jax.studies.tune_record import compare
from physarum_jax.studies.variability import bootstrap_ci, seed_study, seeds_needed
from physarum_jax.testing import tiny_room


def test_intervals_and_seeds_needed():
    from scipy import stats

    from physarum_jax.studies.variability import t_interval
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


SPEC = """
arena = "t.png"
steps = 60
strategy = "{strategy}"
generations = {generations}
population_size = 4
seeds = 1
validation_seeds = 2
heldout_seeds = 2
[tune]
sensor_offset = {{ init = 7.0, lo = 3.0, hi = 12.0 }}
"""


def _tuner(tmp_path, strategy="cma_es", generations=2):
    if not (tmp_path / "t.png").exists():
        tiny_room(tmp_path, population=500, name="t")
    (tmp_path / f"{strategy}.toml").write_text(SPEC.format(strategy=strategy, generations=generations))
    return Tuner(load_tune_spec(tmp_path / f"{strategy}.toml"))


@pytest.mark.slow
def test_tune_runs_real_generations_and_compares_on_heldout_seeds(tmp_path):
    tuner = _tuner(tmp_path)
    state, record = tuner.run(progress=False)
    hist = record["history"]
    assert len(hist) == 2 and [r["generation"] for r in hist] == [0, 1]
    assert all(np.isfinite(r["mean_objective"]) and r["best_objective"] <= r["mean_objective"] for r in hist)
    assert record["best"]["validation"] <= record["defaults_validation"]     # never worse than the start
    held = tuner.heldout({"defaults": tuner.z0, "best": np.asarray(record["best"]["z"])})
    assert len(held["best"]["objective"]) == 2
    cmp = compare(held)["best_minus_defaults"]
    diff = np.asarray(held["best"]["objective"]) - np.asarray(held["defaults"]["objective"])
    assert np.isclose(cmp["mean"], diff.mean()) and (np.isnan(cmp["lo"]) or cmp["lo"] <= cmp["mean"] <= cmp["hi"])


@pytest.mark.slow
def test_a_pooled_spec_runs_every_candidate_on_every_arena(tmp_path):
    """A spec naming two arenas: each point's objectives are its objectives on each arena alone,
    side by side (the same seeds), and the held-out runs pair by arena and seed."""
    tiny_room(tmp_path, population=500, name="t")
    tiny_room(tmp_path, population=300, name="u")
    text = SPEC.format(strategy="cma_es", generations=1)
    (tmp_path / "u.toml.spec").write_text(text.replace('arena = "t.png"', 'arena = "u.png"'))
    (tmp_path / "pool.toml").write_text(text.replace('arena = "t.png"', 'arena = ["t.png", "u.png"]'))
    pooled = Tuner(load_tune_spec(tmp_path / "pool.toml"))
    (tmp_path / "t.toml.spec").write_text(text)
    alone = [Tuner(load_tune_spec(tmp_path / f"{n}.toml.spec")) for n in ("t", "u")]
    points, seeds = [pooled.z0, np.array([0.8], np.float32)], [3, 4]
    got = pooled.evaluate(points, seeds)
    assert got.shape == (2, 4)
    np.testing.assert_array_equal(got, np.concatenate([t.evaluate(points, seeds) for t in alone], axis=1))
    held = pooled.heldout({"defaults": pooled.z0})["defaults"]
    assert len(held["objective"]) == 4 and [a["arena"] for a in held["per_arena"]] == pooled.files
    assert held["per_arena"][1]["objective"] == alone[1].heldout({"defaults": pooled.z0})["defaults"]["objective"]


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_each_strategy_moves_towards_a_known_minimum(tmp_path, strategy):
    """On a smooth objective with its minimum at 9.5 (inside [3, 12]; the start is 7), every
    strategy's best ends closer to it than the start, and the best is never worse than the start."""
    tuner = _tuner(tmp_path, strategy, generations=12)
    tuner.objective = lambda dicts, seeds, frames=False: (
        np.array([(d["sensor_offset"] - 9.5) ** 2 for d in dicts]), None)
    _, record = tuner.run(progress=False)
    best = tuner.to_params(record["best"]["z"])["sensor_offset"]
    assert abs(best - 9.5) < abs(7.0 - 9.5) / 2, (strategy, best)
    assert record["best"]["validation"] <= record["defaults_validation"] == (7.0 - 9.5) ** 2


@pytest.mark.parametrize("rule", ["pooled", "every_arena"])
def test_every_arena_rule_keeps_the_best_and_the_search_no_worse_than_the_defaults_on_each_arena(tmp_path, rule):
    """Two arenas, a smooth objective each: (SO - 9.5)^2 on the first, max(0, SO - 8)^2 on the
    second, so the pooled minimum (8.75) is worse than the start (7) on the second arena.  Pooled,
    the best goes past 8; under ``every_arena`` it stays at or below 8 and still improves on the
    first arena."""
    tiny_room(tmp_path, population=500, name="t")
    tiny_room(tmp_path, population=300, name="u")
    text = SPEC.format(strategy="cma_es", generations=12).replace('arena = "t.png"', 'arena = ["t.png", "u.png"]')
    (tmp_path / "pool.toml").write_text(text.replace("[tune]", f'best_rule = "{rule}"\n[tune]'))
    tuner = Tuner(load_tune_spec(tmp_path / "pool.toml"))
    first = lambda so: (so - 9.5) ** 2          # noqa: E731
    second = lambda so: max(0.0, so - 8.0) ** 2  # noqa: E731
    tuner.objective = lambda dicts, seeds, frames=False: (
        np.array([first(d["sensor_offset"]) for d in dicts] + [second(d["sensor_offset"]) for d in dicts]), None)
    state, record = tuner.run(progress=False)
    best = tuner.to_params(record["best"]["z"])["sensor_offset"]
    assert record["defaults_validation_per_arena"] == [first(7.0), 0.0]
    assert first(best) < first(7.0) and record["best"]["validation"] < record["defaults_validation"]
    assert (best <= 8.0) if rule == "every_arena" else (best > 8.0), (rule, best)
    # The strategy follows the rule too: its mean settles near the constrained minimum (8), not
    # the pooled one (8.75).
    mean = tuner.to_params(tuner.last_point(state, record))["sensor_offset"]
    assert (abs(mean - 8.0) < 0.3) if rule == "every_arena" else (abs(mean - 8.75) < 0.3), (rule, mean)


@pytest.mark.slow
def test_tuning_resumes_bit_identically(tmp_path):
    """Interrupted after its first generation, the same run resumes from its checkpoint and ends
    where an uninterrupted run ends, bit for bit."""
    whole = _tuner(tmp_path, generations=3)
    _, expected = whole.run(progress=False, checkpoint=tmp_path / "ck_whole")
    part = _tuner(tmp_path, generations=3)
    real, calls = part.generation, []

    def stop_at_second(g, state, record):
        if g == 1:
            raise KeyboardInterrupt
        calls.append(g)
        return real(g, state, record)
    part.generation = stop_at_second
    with pytest.raises(KeyboardInterrupt):
        part.run(progress=False, checkpoint=tmp_path / "ck")
    resumed = _tuner(tmp_path, generations=3)
    _, got = resumed.run(progress=False, checkpoint=tmp_path / "ck")
    assert calls == [0] and got == expected


def test_tune_command_writes_its_outputs_and_says_when_it_loses(tmp_path, capsys):
    from physarum_jax.cli.main import main
    from physarum_jax.studies.results import load
    _tuner(tmp_path, generations=2)
    assert main(["tune", str(tmp_path / "cma_es.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    res = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert set(res["heldout"]) == {"defaults", "best", "last"}
    rec = res["recommendation"]
    err = capsys.readouterr().err
    if rec["beats_defaults"]:
        assert rec["from"] == "best" and "do not beat" not in err
    else:
        assert rec["from"] == "defaults" and rec["params"] == res["heldout"]["defaults"]["params"]
        assert len([ln for ln in err.splitlines() if "do not beat the defaults" in ln]) == 1
    gens = load(tmp_path / "o")
    assert list(gens.generation) == [0, 1] and "best_validation" in gens.columns


def test_the_objective_ranks_constructed_blobs_honestly():
    """A thin path beats a thick band, which beats a filled blob; a broken thin band beats every
    blob that has not thinned; thinning a filled blob lowers its score."""
    from physarum_jax.studies.objective import make_objective
    from physarum_jax.testing import two_source_arena
    a = two_source_arena()
    f = jax.jit(make_objective(a, penalty=1.0))
    score = lambda occ: float(f(jnp.asarray(occ, jnp.uint8))["objective"])  # noqa: E731
    filled = np.zeros(a.shape, np.uint8)
    filled[2:-2, 2:-2] = 1
    thick = np.zeros(a.shape, np.uint8)
    thick[12:50, 8:92] = 1                   # 38 px wide: connected, not thin
    half = np.zeros(a.shape, np.uint8)
    half[2:-2, 2:60] = 1                     # a filled half: not thin, not connected
    band = np.zeros(a.shape, np.uint8)
    band[27:34, 8:92] = 1                    # a 7-px band joining the sources: a path
    broken = band.copy()
    broken[:, 45:55] = 0                     # the same band, cut
    s = {k: score(v) for k, v in dict(filled=filled, thick=thick, half=half, band=band, broken=broken).items()}
    assert s["band"] < 1.01
    assert s["band"] < s["broken"] < s["thick"] < s["filled"], s
    assert s["broken"] < s["half"]
    assert 2.0 < s["broken"] <= 2.5 < s["thick"] <= 3.0 and s["filled"] <= 3.0


def test_tune_spec_errors(tmp_path):
    from physarum_jax.errors import InputError
    tiny_room(tmp_path, population=300, name="x")    # the arena exists, so the check named is reached
    (tmp_path / "s.toml").write_text("arena = 'x.png'\nsteps = 10\n[tune]\ndivision_interval = { lo = 1, hi = 2 }\n")
    with pytest.raises(InputError, match="not a continuous"):
        load_tune_spec(tmp_path / "s.toml")


@pytest.mark.parametrize(
    "line, match",
    [
        ("penalty = -5.0", "must be >= 0.0, got -5.0 at penalty"),
        ("penalty = nan", "must be finite, got nan at penalty"),
        ("seed = -1", "must be >= 0, got -1 at seed"),
        ("seed = 1.5", "must be an integer, got 1.5 at seed"),
        ("seeds = true", "must be an integer, got True at seeds"),
        ("heldout_seeds = 'x'", "must be an integer, got 'x' at heldout_seeds"),
        ("sigma = 0", "must be >= 1e-06, got 0.0 at sigma"),
        ("generations = 0", "must be >= 1, got 0 at generations"),
        (
            "strategy = 'adam'",
            "unknown strategy 'adam'; choose from cma_es, open_es, snes, pgpe, random_search at strategy",
        ),
        (
            "strategy = 'open_es'\npopulation_size = 5",
            "open_es samples antithetic pairs: population_size must be even, got 5 at population_size",
        ),
        ("population = -3", "must be >= 1, got -3 at population"),
        ("params = 3", "must be a table { ... }, got 3 at [params]"),
        ("best_rule = 'worst'", "unknown best_rule 'worst'; choose from pooled, every_arena at best_rule"),
    ],
)
def test_tune_spec_values_are_checked(tmp_path, line, match):
    from physarum_jax.errors import InputError
    tiny_room(tmp_path, population=300, name="x")
    (tmp_path / "s.toml").write_text(
        f"arena = 'x.png'\nsteps = 10\n{line}\n[tune]\nsensor_offset = {{ lo = 3, hi = 9 }}\n"
    )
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
