"""Drift of the parallel model from Jones's sequential update (experiments/drift.py).

One figure at full scale with two seeds per engine is slow-marked (``pytest -m slow``, which
.ci/run runs after the default suite); the full table (every figure, 8 seeds, about an hour on
2 cores) is ``pytest -m hours``.
Targets of the full table: population half-life within 5 %, median readout ratio within
0.01, single-path fraction within 1/8 (docs/fidelity.md)."""
import json
from pathlib import Path
import subprocess
import sys

import pytest

from physarum_jax.runs.reference import has_compiler

ROOT = Path(__file__).resolve().parents[1]


def drift(tmp_path, arenas, seeds):
    """{(arena, engine): summary} from experiments/drift.py."""
    out = tmp_path / "drift.json"
    subprocess.run([sys.executable, str(ROOT / "experiments" / "drift.py"), "--arenas", arenas, "--seeds",
                    str(seeds), "--variants", "seq,par", "--out", str(out)], check=True, capture_output=True)
    return {(r["arena"], r["variant"]): r["summary"] for r in json.loads(out.read_text())["results"]}


@pytest.mark.slow
@pytest.mark.skipif(not has_compiler(), reason="numba not installed")
def test_fig1_drift_at_scale(tmp_path):
    """Fig. 1 at its full length and population (24,000 agents, 5,000 steps), 2 seeds per engine."""
    res = drift(tmp_path, "fig1", 2)
    seq, par = res[("fig1", "seq")], res[("fig1", "par")]
    assert abs(par["half_life"] / seq["half_life"] - 1) <= 0.05
    assert seq["path_found"] == par["path_found"] == 1.0
    assert abs(par["median_readout_ratio"] - seq["median_readout_ratio"]) <= 0.01


@pytest.mark.hours
@pytest.mark.skipif(not has_compiler(), reason="numba not installed")
def test_full_drift_table_meets_the_targets(tmp_path):
    res = drift(tmp_path, ",".join(f"fig{k}" for k in range(1, 9)), 8)
    for k in range(1, 9):
        seq, par = res[(f"fig{k}", "seq")], res[(f"fig{k}", "par")]
        assert abs(par["half_life"] / seq["half_life"] - 1) <= 0.05, k
        assert abs(par["median_readout_ratio"] - seq["median_readout_ratio"]) <= 0.01, k
        assert abs(par["single_path"] - seq["single_path"]) <= 1 / 8, k
