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
# Evolution strategies with antithetic sampling and rank shaping estimate a gradient of the
# objective (octile length ratio from the JAX-native metrics, plus a penalty with no path) in
# normalised parameter coordinates; optax's adam takes the step.  We plot the objective per
# generation and compare defaults and tuned parameters on held-out seeds.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from _common import SMOKE, arena_path
from physarum_jax.tune import Tuner, load_tune_spec

work = Path(tempfile.mkdtemp())
gens, pairs, steps, held = (2, 2, 100, 2) if SMOKE else (4, 3, 3000, 4)
(work / "tune.toml").write_text(f"""
arena = "{arena_path()}"
steps = {steps}
generations = {gens}
pairs = {pairs}
seeds = 1
sigma = 0.1
learning_rate = 0.1
heldout_seeds = {held}
[tune]
sensor_offset = {{ init = 7.0, lo = 3.0, hi = 12.0 }}
rotation_angle = {{ init = 45.0, lo = 15.0, hi = 75.0 }}
""")
tuner = Tuner(load_tune_spec(work / "tune.toml"))
tuned, history = tuner.run(progress=False)
print("tuned:", tuned)

# %%
fig, ax = plt.subplots(1, 2, figsize=(9, 3))
g = [h["generation"] for h in history]
ax[0].plot(g, [h["mean_objective"] for h in history], label="mean")
ax[0].plot(g, [h["best_objective"] for h in history], label="best")
ax[0].set_xlabel("generation")
ax[0].set_ylabel("objective")
ax[0].legend()
for name in tuned:
    ax[1].plot(g, [h["params"][name] for h in history], label=name)
ax[1].set_xlabel("generation")
ax[1].legend()
plt.show()

# %%
held = tuner.heldout(tuned)
for k, v in held.items():
    print(k, {kk: vv for kk, vv in v.items() if kk != "objective"})
