# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tuning curves
#
# Evolution strategies from evosax (CMA-ES, OpenAI-ES, SNES) and random search tune the sensor
# offset and rotation angle on the Fig. 1 arena, at a fixed step budget. The objective
# (`physarum_jax/objective.py`) is the octile length ratio where the blob holds a path, and a
# graded penalty above it where it does not. Every candidate of a generation sees the same
# seeds; each generation's best is re-evaluated on fixed validation seeds, and the best so far is
# the one with the lowest validation mean. We plot that best against generation for each
# strategy, with a band over restarts (different strategy seeds), then compare the best and the
# defaults on held-out seeds.

# %%
from pathlib import Path
import tempfile

from _common import SMOKE, arena_path
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from physarum_jax.studies import Tuner, compare, load_tune_spec

work = Path(tempfile.mkdtemp())
gens, size, steps, held, restarts = (2, 4, 60, 2, 1) if SMOKE else (4, 4, 3000, 8, 2)
strategies = ["cma_es", "open_es", "snes", "random_search"]
arena = arena_path()


def tuner(strategy, seed):
    spec = work / f"{strategy}_{seed}.toml"
    spec.write_text(f"""
arena = "{arena}"
steps = {steps}
strategy = "{strategy}"
generations = {gens}
population_size = {size}
seeds = 1
validation_seeds = 2
heldout_seeds = {held}
seed = {seed}
[tune]
sensor_offset = {{ init = 7.0, lo = 3.0, hi = 12.0 }}
rotation_angle = {{ init = 45.0, lo = 15.0, hi = 75.0 }}
""")
    return Tuner(load_tune_spec(spec))


rows, best = [], {}
for strategy in strategies:
    for seed in range(restarts):
        t = tuner(strategy, seed)
        _, record = t.run(progress=False)
        rows += [{"strategy": strategy, "restart": seed, **h} for h in record["history"]]
        best[(strategy, seed)] = (t, record)
curves = pd.DataFrame(rows)
print(curves.groupby(["strategy", "generation"]).best_validation.agg(["mean", "min", "max"]).round(4).to_string())

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for strategy, g in curves.groupby("strategy"):
    band = g.groupby("evaluations").best_validation.agg(["mean", "min", "max"])
    ax.plot(band.index, band["mean"], label=strategy)
    ax.fill_between(band.index, band["min"], band["max"], alpha=0.2)
ax.set_xlabel("runs evaluated")
ax.set_ylabel("best validation objective")
ax.legend()
plt.show()

# %% [markdown]
# The best point of the first CMA-ES restart against the defaults on held-out seeds (paired
# t-interval of the difference; negative favours the tuned point).

# %%
t, record = best[("cma_es", 0)]
heldout = t.heldout({"defaults": t.z0, "best": np.asarray(record["best"]["z"])})
print("tuned:", t.to_params(record["best"]["z"]))
for k, v in heldout.items():
    print(k, {kk: vv for kk, vv in v.items() if kk != "objective"})
print(compare(heldout))
