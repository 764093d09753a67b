"""The notebooks execute (smoke switch on) and their .py and .ipynb pairs agree."""
from pathlib import Path

import jupytext
from nbclient import NotebookClient
import nbformat
import pytest

NB = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ["path_quality", "seed_reproducibility", "tuning_curves", "study_analysis", "flow_model"]


@pytest.mark.parametrize("name", NAMES)
def test_pair_in_sync(name):
    py = jupytext.read(NB / f"{name}.py")
    ipynb = nbformat.read(NB / f"{name}.ipynb", as_version=4)
    assert [c.source for c in py.cells] == [c.source for c in ipynb.cells]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes(name, monkeypatch):
    monkeypatch.setenv("PHYSARUM_SMOKE", "1")
    nb = jupytext.read(NB / f"{name}.py")
    NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(NB)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert KEY_OUTPUT[name] in text, text[-2000:]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure drawn"


# The line each notebook must print in smoke mode: its main result, not merely "ran".
KEY_OUTPUT = {"path_quality": "path found fraction:",
              "seed_reproducibility": "== alone, chunked differently: True",
              "tuning_curves": "tuned: {",
              "study_analysis": "converged fraction per offset:",
              "flow_model": "gradient agrees: True"}
