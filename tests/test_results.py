"""The analysis API: run, plan and sweep folders as DataFrames with param_id and every
resolved parameter; run series in long form; manifests with inputs and environment."""
import json
from pathlib import Path

import pytest

from physarum_jax.cli.main import main
from physarum_jax.errors import InputError
from physarum_jax.model.params import SCALAR_FIELDS
from physarum_jax.studies.results import load, load_series
from physarum_jax.testing import tiny_room

pd = pytest.importorskip("pandas")
MAP = Path(__file__).parent / "data" / "arena.map"


@pytest.mark.slow
def test_run_and_plan_folders_load(tmp_path):
    png = tiny_room(tmp_path, population=500)
    out = tmp_path / "run"
    assert main(["run", str(png), "--steps", "100", "--seeds", "2", "--every", "50", "--out", str(out), "--quiet",
                 "--param", "sensor_offset=6"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert str(png) in man["inputs"] and str(png.with_suffix(".toml")) in man["inputs"]
    assert man["params"]["sensor_offset"] == 6.0 and set(man["params"]) == set(SCALAR_FIELDS)
    assert man["seeds"] == [0, 1] and man["steps"] == 100 and man["python"] and man["versions"]["jax"]
    df = load(out)
    assert list(df["seed"]) == [0, 1] and (df["param_id"] == 0).all() and (df["sensor_offset"] == 6.0).all()
    assert set(SCALAR_FIELDS) <= set(df.columns) and "series" not in df.columns
    s = load_series(out)
    assert set(s.columns) == {"seed", "param_id", "t", "metric", "value"}
    pop = s[(s.metric == "population") & (s.seed == 1)]
    assert list(pop.t) == [0, 50, 100] and pop.value.iloc[0] == 500
    out = tmp_path / "plan"
    assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--max-steps", "100", "--every", "50",
                 "--seeds", "2", "--out", str(out), "--quiet"]) == 0
    df = load(out)
    assert len(df) == 2 and {"start", "goal", "length_ratio", "converged_step", "damping"} <= set(df.columns)
    with pytest.raises(InputError, match="run folders only"):
        load_series(out)


def test_sweep_folder_loads_with_param_ids(tmp_path):
    from physarum_jax.studies.sweep import run_sweep
    tiny_room(tmp_path, population=400, name="t")
    (tmp_path / "spec.toml").write_text('arena = "t.png"\nsteps = 50\nevery = 50\nseeds = 2\n'
                                        '[params]\ndamping = 0.8\n[grid]\nsensor_offset = [5.0, 7.0]\n')
    run_sweep(tmp_path / "spec.toml", tmp_path / "sw", progress=False)
    df = load(tmp_path / "sw")
    assert len(df) == 4 and sorted(df.param_id.unique()) == [0, 1]
    assert (df.groupby("param_id").sensor_offset.nunique() == 1).all()
    assert ((df["damping"] - 0.8).abs() < 1e-6).all() and (df["rotation_angle"] == 45.0).all()   # resolved (float32)
    man = json.loads((tmp_path / "sw" / "manifest.json").read_text())
    assert str(tmp_path / "t.toml") in man["inputs"]
    assert man["git_commit"] is None or len(man["git_commit"]) == 40


def test_not_an_output_folder(tmp_path):
    with pytest.raises(InputError, match="holds no run"):
        load(tmp_path)
