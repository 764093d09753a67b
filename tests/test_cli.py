"""The command line end to end, and its one-line error messages."""
import json
from pathlib import Path


from physarum_jax.testing import tiny_room
import pytest

from physarum_jax.cli import main

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def tiny_png(tmp_path_factory):
    d = tmp_path_factory.mktemp("arena")
    tiny_room(d, population=700, name="tiny")
    return d / "tiny.png"


def test_run_writes_outputs_and_metrics(tiny_png, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(tiny_png), "--steps", "200", "--seeds", "2", "--every", "50", "--out", str(out), "--quiet"]) == 0
    for f in ("final.png", "montage.png", "run.gif", "metrics.json"):
        assert (out / f).stat().st_size > 0
    rows = json.loads((out / "metrics.json").read_text())
    assert [r["seed"] for r in rows] == [0, 1]
    for r in rows:
        for key in ("final_population", "path_found", "path_length", "optimal_length", "length_ratio",
                    "hausdorff", "band_width", "clearance_min", "clearance_mean", "n_loops",
                    "converged_step", "single_path_step", "readout_step", "readout_length_ratio"):
            assert key in r
        assert r["final_population"] <= 700 and r["optimal_length"] > 0
    # rerunning the same command resumes from the finished checkpoint and gives the same metrics
    assert main(["run", str(tiny_png), "--steps", "200", "--seeds", "2", "--every", "50", "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "metrics.json").read_text()) == rows


@pytest.mark.parametrize("args, msg", [
    (["--param", "dampng=0.5"], "unknown parameter 'dampng'"),
    (["--param", "damping=2"], "damping=2.0 out of range"),
    (["--param", "damping"], "expected NAME=VALUE"),
    (["--steps", "0"], "--steps: must be >= 1"),
    (["--every", "7"], "does not divide"),
    (["--population", "100000"], "population 100000 out of range"),
])
def test_run_bad_arguments(tiny_png, tmp_path, capsys, args, msg):
    rc = main(["run", str(tiny_png), "--steps", "100", "--out", str(tmp_path / "o"), "--quiet"] + args)
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err and err.count("\n") == 1


def test_run_missing_arena(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.png"), "--out", str(tmp_path)]) == 2
    assert "nope.png: no such file" in capsys.readouterr().err


def test_optimum_scen_and_points(capsys):
    assert main(["optimum", str(DATA / "arena.map"), "--scen", str(DATA / "arena.map.scen")]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 40 and all(r["euclidean"] <= r["octile"] + 1e-9 for r in rows)
    assert main(["optimum", str(DATA / "arena.map"), "--start", "1,11", "--goal", "1,12"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["octile"] == 1.0
    assert main(["optimum", str(DATA / "arena.map"), "--start", "0,0", "--goal", "1,12"]) == 2
    assert "not a free cell" in capsys.readouterr().err


def test_run_on_moving_ai_map(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["run", str(DATA / "arena.map"), "--start", "5,25", "--goal", "40,25", "--steps", "100",
                 "--every", "50", "--seeds", "1", "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "metrics.json").read_text())[0]["optimal_length"] > 30
