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
# # Reproducibility by seed
#
# 1. The same (arena, parameters, seed) gives bitwise the same run whatever the batch it is in.
# 2. Seed-to-seed variability of the path metrics, with bootstrap confidence intervals and the
#    number of seeds needed for a given interval width.

# %%
from _common import SMOKE, arena_path
import matplotlib.pyplot as plt
import numpy as np

from physarum_jax import ArenaOptimum, Model, load_arena, run_batch
from physarum_jax.stats import seed_metrics
from physarum_jax.studies import bootstrap_ci, seeds_needed

arena = load_arena(arena_path())
model = Model.build(arena)
steps, every, n = (150, 50, 4) if SMOKE else (4000, 100, 8)

# %% [markdown]
# ## Bitwise equality across batch composition

# %%
big = run_batch(model, model.params(), list(range(n)), steps, every)
alone = run_batch(model, model.params(), [n - 1], steps, every, chunk_steps=every)
same = np.array_equal(big.occ[n - 1], alone.occ[0]) and np.array_equal(
    np.asarray(big.state.trail)[n - 1], np.asarray(alone.state.trail)[0])
print(f"seed {n - 1} in a batch of {n} == alone, chunked differently: {same}")
assert same

# %% [markdown]
# ## Variability of the metrics over seeds

# %%
rows = seed_metrics(big, ArenaOptimum(arena))
for m in ("final_population", "length_ratio", "band_width", "hausdorff", "clearance_mean"):
    x = np.array([r[m] if r[m] is not None else np.nan for r in rows], float)
    mean, lo, hi = bootstrap_ci(x)
    print(f"{m:18s} mean {mean:9.4f}  95% CI [{lo:9.4f}, {hi:9.4f}]  sd {np.nanstd(x, ddof=1):8.4f}  "
          f"seeds for width 10% of mean: {seeds_needed(x, 0.1 * abs(mean)) if np.isfinite(mean) else None}")

# %%
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(big.t, big.population.T, color="k", alpha=0.4)
ax.set_xlabel("step")
ax.set_ylabel("live agents")
ax.set_title(f"{n} seeds")
plt.show()
