"""Copy what the docs show from results/ (ignored by git) into docs/ (committed), and write
the parameter tables of docs/model.md and the API reference docs/api.md from the code.

    python experiments/collect_docs.py [--results results] [--docs docs]
"""
import argparse
from pathlib import Path
import shutil

BEGIN, END = "<!-- parameter-tables:begin -->", "<!-- parameter-tables:end -->"


def with_parameter_tables(text):
    """docs/model.md's text with the block between the markers made from physarum_jax.model.params."""
    from physarum_jax.model.params import parameter_tables
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n\n{parameter_tables()}\n{END}{tail}"


API_PACKAGES = ("physarum_jax", "physarum_jax.model", "physarum_jax.runs", "physarum_jax.stats",
                "physarum_jax.flow", "physarum_jax.planner", "physarum_jax.studies", "physarum_jax.cli")


def api_page():
    """docs/api.md: for each package, its docstring and every name of its ``__all__``, each
    documented where it is defined."""
    import importlib
    out = ["# API reference", "",
           "The public names of each package: `from physarum_jax import Model` or",
           "`from physarum_jax.planner import run_plans`. Written from each package's `__all__` by",
           "`python experiments/collect_docs.py`.", ""]
    for name in API_PACKAGES:
        pkg = importlib.import_module(name)
        out += [f"## `{name}`", "", pkg.__doc__.strip(), ""]
        for n in pkg.__all__:
            obj = getattr(pkg, n)
            where = getattr(obj, "__module__", None) if callable(obj) else None
            if where is None:   # a constant: documented with the module that defines it
                where = f"{name}.{pkg._NAMES[n]}" if name != "physarum_jax" else None
                if where is None:
                    continue
                out += [f"- `{n}`: see `{where}`", ""]
                continue
            if name == "physarum_jax":
                out.append(f"- `{n}`, from `{where}`")
                continue
            out += [f"::: {where}.{n}", ""]
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default="results")
    ap.add_argument("--docs", default="docs")
    a = ap.parse_args()
    res, docs = Path(a.results), Path(a.docs)
    model = docs / "model.md"
    model.write_text(with_parameter_tables(model.read_text()))
    (docs / "api.md").write_text(api_page())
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
