"""Execute the notebooks and store their outputs in the .ipynb files.

    python experiments/run_notebooks.py [--smoke]
"""
import argparse
import os
from pathlib import Path

import jupytext
from nbclient import NotebookClient
import nbformat

NB = Path(__file__).resolve().parents[1] / "notebooks"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument(
        "names", nargs="*",
        default=["path_quality", "seed_reproducibility", "tuning_curves", "study_analysis", "flow_model"]
    )
    a = ap.parse_args()
    if a.smoke:
        os.environ["PHYSARUM_SMOKE"] = "1"
    for name in a.names:
        nb = jupytext.read(NB / f"{name}.py")
        NotebookClient(nb, timeout=3600, kernel_name="python3", resources={"metadata": {"path": str(NB)}}).execute()
        nbformat.write(nb, NB / f"{name}.ipynb")
        print("executed", name)


if __name__ == "__main__":
    main()
