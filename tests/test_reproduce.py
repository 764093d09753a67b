"""A tiny smoke version of every figure: the whole pipeline runs and writes its outputs."""
import json

from PIL import Image
import pytest

from physarum_jax.studies.reproduce import FIGURES, run_figure


# Figs. 4 and 7 stay in the default suite (sources removed by events; exposure obstacles); the
# rest are checks of minutes.
@pytest.mark.parametrize("name", [n if n in ("fig4", "fig7") else pytest.param(n, marks=pytest.mark.slow)
                                  for n in sorted(FIGURES)])
def test_figure_smoke(name, tmp_path):
    s = run_figure(name, seeds=1, out=tmp_path, progress=False, smoke=True)
    d = tmp_path / name
    for f in ("montage.png", "run.gif", "metrics.json", "summary.json", "final.png"):
        assert (d / f).stat().st_size > 0
    rows = json.loads((d / "metrics.json").read_text())
    assert [r["seed"] for r in rows] == [0]
    for key in ("seeds", "path_found_fraction", "single_path_fraction", "median_length_ratio"):
        assert key in s["final"] and key in s["readout"]
    fig = FIGURES[name]
    if fig.baseline:
        assert "solid_baseline" in s
    if fig.phases:
        assert set(s["phases"]) == {lab for lab, _ in fig.phases}
    if fig.network:
        assert "all_connected_fraction" in s
    # montage: one panel per time point (twice as many with the field), laid out in fig.cols
    # columns; panels of one size with 4-px gaps, so the image is an exact grid of them.
    w, h = Image.open(d / "montage.png").size
    n = len(fig.panels) * (2 if fig.field else 1)
    rows = -(-n // fig.cols)
    assert (w + 4) % fig.cols == 0 and (h + 4) % rows == 0, (w, h, fig.cols, rows)
    assert (w + 4) // fig.cols > 4 + 14 and (h + 4) // rows > 4 + 14     # a frame and its label
