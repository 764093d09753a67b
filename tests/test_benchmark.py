"""The benchmark harness on a tiny case: every field the docs' tables and JSON promise."""
import json

import pytest

from physarum_jax.studies import benchmark


@pytest.mark.slow
def test_time_cases_reports_each_case(tmp_path, monkeypatch):
    arena = benchmark.bench_arena(40, 500)
    rows = benchmark.time_cases([(arena, 1, "scatter", 20), (arena, 2, "sort", 20)], repeats=2)
    assert len(rows) == 2
    for r in rows:
        assert len(r["repeat_rates"]) == 2 and all(x > 0 for x in r["repeat_rates"])
        assert min(r["repeat_rates"]) <= r["agent_steps_per_s"] <= r["max_agent_steps_per_s"]
        assert r["compile_s"] > 0 and r["devices"] == 1
        assert 0 < r["mean_alive"] <= r["capacity"] * 2


@pytest.mark.slow
def test_a_batch_in_groups_counts_the_same_agents(monkeypatch):
    """A case runs its batch in the groups run_batch makes (here, on one device, the whole
    batch); one run per group counts the same agents alive as the whole batch in one call
    (the runs have the same bits either way)."""
    arena = benchmark.bench_arena(40, 500)
    whole = benchmark.time_cases([(arena, 2, "scatter", 20)], repeats=1)[0]
    monkeypatch.setattr(benchmark, "group_size_for", lambda n, d, p: 1)
    groups = benchmark.time_cases([(arena, 2, "scatter", 20)], repeats=1)[0]
    assert (whole["group"], groups["group"]) == (2, 1)
    assert groups["mean_alive"] == whole["mean_alive"]
    _, info = benchmark.prepare_case(arena, 4, "scatter", 20, group=3)   # 3 does not divide 4
    assert info["group"] == 2


@pytest.mark.slow
def test_main_writes_json(tmp_path, monkeypatch):
    # Shrink the cases so the whole command runs in seconds; the code path is the real one.
    real = benchmark.bench_arena
    monkeypatch.setattr(benchmark, "bench_arena", lambda size, agents: real(40, 500))
    monkeypatch.setattr(benchmark, "time_reference", lambda arena, steps: 1000.0)
    out = tmp_path / "bench.json"
    from physarum_jax.cli.main import build_parser
    benchmark.run(build_parser().parse_args(["bench", "--quick", "--cases", "b", "--json", str(out)]))
    rows = json.loads(out.read_text())
    from physarum_jax.runs.reference import has_compiler
    seq = "sequential (numba)" if has_compiler() else "sequential (interpreted)"
    assert [r["claim"] for r in rows] == ["scatter", "sort", seq]
    for r in rows[:2]:
        for k in ("case", "lattice", "agents", "batch", "claim", "agent_steps_per_s", "compile_s"):
            assert k in r
        assert r["speedup_vs_sequential"] == r["agent_steps_per_s"] / 1000.0


@pytest.mark.slow
def test_whole_run_case_reports_both_settings(monkeypatch):
    """The run case on a short Fig. 1: one row per compaction setting, live agent-steps/s from
    the populations, and the ratio of wall times (the numbers themselves go to docs/performance.md)."""
    monkeypatch.setattr(benchmark, "RUN_CASES", (("fig1", 2, 500),))
    on, off = benchmark.time_runs(1)
    assert (on["compaction"], off["compaction"]) == ("on", "off") and on["figure"] == "fig1"
    assert on["final_population"] == off["final_population"]            # the same runs
    for r in (on, off):
        assert r["wall_s"] >= r["run_s"] > 0 and r["live_agent_steps_per_s"] > 0
    assert on["wall_vs_off"] == on["wall_s"] / off["wall_s"]
    assert on["in_process_wall_s"] > 0 and on["in_process_compile_s"] >= 0


def test_unknown_case_or_claim_is_one_message(capsys):
    from physarum_jax.cli.main import main
    assert main(["bench", "--cases", "a,x"]) == 2
    assert "--cases: unknown 'x'; choose from a, b, c, gpu, run" in capsys.readouterr().err
    assert main(["bench", "--claims", "fast"]) == 2
    assert "--claims: unknown 'fast'; choose from scatter, sort" in capsys.readouterr().err
