"""The full drift table (about an hour on 2 cores): slow-marked, run with ``pytest -m slow``.

Parallel (defaults) against sequential, 8 seeds, on every figure arena: population half-life
within 5 %, median readout ratio within 0.01, single-path fraction within 1/8."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from physarum_jax.reference import has_compiler

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.skipif(not has_compiler(), reason="numba not installed")
def test_full_drift_table_meets_the_targets(tmp_path):
    out = tmp_path / "drift.json"
    figs = ",".join(f"fig{k}" for k in range(1, 9))
    subprocess.run([sys.executable, str(ROOT / "experiments" / "drift.py"), "--arenas", figs, "--seeds", "8",
                    "--variants", "seq,par", "--out", str(out)], check=True)
    res = {(r["arena"], r["variant"]): r["summary"] for r in json.loads(out.read_text())["results"]}
    for k in range(1, 9):
        seq, par = res[(f"fig{k}", "seq")], res[(f"fig{k}", "par")]
        assert abs(par["half_life"] / seq["half_life"] - 1) <= 0.05, k
        assert abs(par["median_readout_ratio"] - seq["median_readout_ratio"]) <= 0.01, k
        assert abs(par["single_path"] - seq["single_path"]) <= 1 / 8, k
