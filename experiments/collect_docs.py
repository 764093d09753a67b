"""Copy what the docs show from results/ (ignored by git) into docs/ (committed), and write
the parameter tables of docs/model.md from the code.

    python experiments/collect_docs.py [--results results] [--docs docs]
"""
import argparse
from pathlib import Path
import shutil

BEGIN, END = "<!-- parameter-tables:begin -->", "<!-- parameter-tables:end -->"


def with_parameter_tables(text):
    """docs/model.md's text with the block between the markers made from physarum_jax.params."""
    from physarum_jax.params import parameter_tables
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n\n{parameter_tables()}\n{END}{tail}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default="results")
    ap.add_argument("--docs", default="docs")
    a = ap.parse_args()
    res, docs = Path(a.results), Path(a.docs)
    model = docs / "model.md"
    model.write_text(with_parameter_tables(model.read_text()))
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    (docs / "results" / "repro").mkdir(parents=True, exist_ok=True)
    for d in sorted((res / "repro").glob("fig*")):
        if (d / "summary.json").exists():
            shutil.copy(d / "montage.png", docs / "figures" / f"{d.name}.png")
            shutil.copy(d / "summary.json", docs / "results" / "repro" / f"{d.name}.json")
    for f in list(res.glob("bench*.json")) + list(res.glob("geodesic*.json")) + list(res.glob("reference_drift.json")):
        shutil.copy(f, docs / "results" / f.name)
    for d in res.glob("tune*"):
        if (d / "tune.json").exists():
            shutil.copy(d / "tune.json", docs / "results" / f"{d.name}.json")


if __name__ == "__main__":
    main()
