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
# # Path quality across a parameter sweep
#
# A grid over sensor offset and rotation angle on the Fig. 1 arena, several seeds each, run as
# vmapped batches by `physarum_jax.studies.sweep`.  We look at the distribution of `length_ratio`
# (blob path / Euclidean geodesic optimum), success rates, a heatmap over the two parameters,
# and example final frames.  Set `PHYSARUM_SMOKE=1` for a tiny, fast version (CI does).

# %%
from pathlib import Path
import tempfile

from _common import SMOKE, arena_path
import matplotlib.pyplot as plt
import numpy as np

from physarum_jax.studies import load, read_results, run_sweep

work = Path(tempfile.mkdtemp())
offsets = [5.0, 7.0] if SMOKE else [5.0, 7.0, 9.0]
angles = [30.0, 45.0] if SMOKE else [30.0, 45.0, 60.0]
steps, every, seeds = (150, 50, 2) if SMOKE else (4000, 100, 2)
spec = work / "spec.toml"
spec.write_text(f"""
arena = "{arena_path()}"
steps = {steps}
every = {every}
seeds = {seeds}
[grid]
sensor_offset = {offsets}
rotation_angle = {angles}
""")
results = run_sweep(spec, work / "out", progress=False)
cols = read_results(results)
print(len(cols["seed"]), "runs;", "columns:", ", ".join(list(cols)[:12]), "...")

# %% [markdown]
# ## Success rate and ratio per parameter set

# %%
df = load(work / "out")   # one row per (parameter set, seed), every resolved parameter a column
found = df.pivot_table(index="sensor_offset", columns="rotation_angle", values="path_found", aggfunc="mean")
ratio = df.pivot_table(index="sensor_offset", columns="rotation_angle", values="length_ratio", aggfunc="median",
                       dropna=False).reindex_like(found)
fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
for a, data, title in ((ax[0], found, "path found fraction"), (ax[1], ratio, "median length ratio")):
    im = a.imshow(data.to_numpy(float), origin="lower", cmap="viridis")
    a.set_xticks(range(len(angles)), [f"{x:g}" for x in angles])
    a.set_yticks(range(len(offsets)), [f"{x:g}" for x in offsets])
    a.set_xlabel("rotation angle (deg)")
    a.set_ylabel("sensor offset (px)")
    a.set_title(title)
    fig.colorbar(im, ax=a)
fig.tight_layout()
print("path found fraction:\n", found.round(3), "\nmedian ratio:\n", ratio.round(4))

# %% [markdown]
# ## Distribution of length ratios

# %%
fig, ax = plt.subplots(figsize=(6, 3))
r = cols["length_ratio"]
ax.hist(r[np.isfinite(r)], bins=20)
ax.set_xlabel("length ratio (blob / optimum)")
ax.set_ylabel("runs")
plt.show()
print("finite ratios:", np.isfinite(r).sum(), "of", r.size, "min", np.nanmin(r) if np.isfinite(r).any() else None)

# %% [markdown]
# ## Example final frames (paper defaults vs the first grid point)

# %%
from physarum_jax import Model, load_arena, run_batch
from physarum_jax.runs import viz

arena = load_arena(arena_path())
model = Model.build(arena)
res = run_batch(model, [model.params(), model.params({"sensor_offset": offsets[0], "rotation_angle": angles[0]})],
                [0, 0], steps, every)
fig, ax = plt.subplots(1, 2, figsize=(9, 4))
for a, b, t in zip(ax, range(2), ("paper defaults", f"SO={offsets[0]}, RA={angles[0]}")):
    a.imshow(viz.frame_rgb(arena.kind, res.occ[b, -1]))
    a.set_title(t)
    a.axis("off")
