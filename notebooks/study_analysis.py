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
# # A study with pandas: populations, path quality against a parameter, convergence, the planner
#
# The outputs of `physarum-jax run`, `sweep` and `plan` load as DataFrames
# (`physarum_jax.studies.results.load`, `load_series`; the columns are listed in docs/outputs.md).
# On the Fig. 1 arena (24,000 agents) we sweep the sensor offset over several seeds and look at
#
# 1. the population against time per parameter set, with bands across seeds;
# 2. the length ratio (blob path / Euclidean geodesic optimum) against the offset, with
#    Student-t 95 % intervals over seeds;
# 3. the distribution of `converged_step` (the first snapshot from which one path holds, see
#    docs/outputs.md, *How a frame is read*);
# 4. the planner's committed results on the Moving AI benchmark maps.
#
# Set `PHYSARUM_SMOKE=1` for a tiny, fast version on a 44 x 30 room (CI does); its numbers
# mean nothing.

# %%
import json
from pathlib import Path
import tempfile

from _common import ROOT, SMOKE, arena_path
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from physarum_jax.cli.main import main as cli
from physarum_jax.studies import load, load_series, t_interval

work = Path(tempfile.mkdtemp())
arena = arena_path()
offsets = [5.0, 7.0] if SMOKE else [5.0, 6.0, 7.0, 8.0, 9.0]
steps, every, seeds = (150, 50, 3) if SMOKE else (5000, 100, 8)
print(f"arena {arena.name}, offsets {offsets}, {seeds} seeds x {steps} steps, snapshots every {every}")

# %% [markdown]
# ## 1. Population against time, per parameter set
#
# One `run` folder per offset; `load_series` gives every snapshot's metrics in long form.

# %%
series = []
for so in offsets:
    out = work / f"run_so{so:g}"
    assert cli(["run", str(arena), "--steps", str(steps), "--every", str(every), "--seeds", str(seeds),
                "--param", f"sensor_offset={so}", "--out", str(out), "--quiet"]) == 0
    series.append(load_series(out).assign(sensor_offset=so))
series = pd.concat(series, ignore_index=True)
pop = series[series.metric == "population"]
bands = pop.groupby(["sensor_offset", "t"])["value"].quantile([0.1, 0.5, 0.9]).unstack()
fig, ax = plt.subplots(figsize=(7, 3.5))
for so, b in bands.groupby(level="sensor_offset"):
    t = b.index.get_level_values("t")
    line, = ax.plot(t, b[0.5], label=f"SO = {so:g} px")
    ax.fill_between(t, b[0.1], b[0.9], color=line.get_color(), alpha=0.25, linewidth=0)
ax.set_xlabel("step")
ax.set_ylabel("live agents")
ax.set_title(f"median and 10-90 % band over {seeds} seeds")
ax.legend()
plt.show()
median = bands[0.5].unstack("sensor_offset")
print("median live agents at the start, middle and end:\n", median.iloc[[0, len(median) // 2, -1]].round(0))

# %% [markdown]
# ## 2. Length ratio against the sensor offset
#
# One `sweep` over the offsets; `load` gives a row per (parameter set, seed) with every
# resolved parameter.  Runs with no path at the end have no ratio; the success fraction is
# shown beside the interval, which is over the runs that found one.

# %%
spec = work / "sweep.toml"
spec.write_text(f'arena = "{arena}"\nsteps = {steps}\nevery = {every}\nseeds = {seeds}\n'
                f"[grid]\nsensor_offset = {offsets}\n")
assert cli(["sweep", str(spec), "--out", str(work / "sweep"), "--quiet"]) == 0
df = load(work / "sweep")


def summary(g):
    m, lo, hi = t_interval(g["length_ratio"])
    return pd.Series({"runs": len(g), "path_found": g["path_found"].mean(), "ratio_mean": m,
                      "ci_lo": lo, "ci_hi": hi, "final_population": g["final_population"].median()})


table = df.groupby("sensor_offset")[["length_ratio", "path_found", "final_population"]].apply(summary)
print(table.round(4))
fig, ax = plt.subplots(figsize=(6, 3.5))
ok = table.dropna(subset=["ratio_mean"])
ax.errorbar(ok.index, ok["ratio_mean"], yerr=[ok["ratio_mean"] - ok["ci_lo"], ok["ci_hi"] - ok["ratio_mean"]],
            fmt="o-", capsize=4)
ax.axhline(1.0, color="grey", linewidth=0.8)
ax.set_xlabel("sensor offset SO (px)")
ax.set_ylabel("length ratio (blob / optimum)")
ax.set_title("mean and t 95 % interval over seeds with a path")
plt.show()

# %% [markdown]
# ## 3. When does the path settle?
#
# `converged_step` is empty (NaN) for runs whose path never held to the end.

# %%
conv = df.pivot(index="seed", columns="sensor_offset", values="converged_step")
print("converged fraction per offset:\n", conv.notna().mean().round(3).to_string())
fig, ax = plt.subplots(figsize=(6, 3.5))
data = [conv[c].dropna().to_numpy() for c in conv.columns]
ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=[f"{c:g}" for c in conv.columns])
ax.set_xlabel("sensor offset SO (px)")
ax.set_ylabel("converged step (steps)")
ax.set_title("converged runs only")
plt.show()

# %% [markdown]
# ## 4. The planner on the Moving AI benchmark maps
#
# The committed results of `experiments/planner.py` (docs/results/planner/, one seed per
# query; docs/planner.md gives the commands).  These are read, not re-run here:
# the 512 x 512 maps take hours on a CPU.  Each file is one preset on one query set
# (docs/results/README.md says which), its own row, never pooled with another.

# %%
def query_set(spec):
    """'map:arena2:16:0' -> 'arena2'; generated arenas and maps go by their family."""
    kind, name = spec.split(":")[:2]
    return {"gen": "generated arenas", "genmap": "generated maps"}.get(kind, name)


rows = []
for f in sorted((ROOT / "docs" / "results" / "planner").glob("test_*.json")):
    d = json.loads(f.read_text())
    for r in d["rows"]:
        rows.append(
            {
                "file": f.stem,
                "preset": d["command"]["preset"],
                "set": query_set(r["arena"]),
                "path_found": r["path_found"],
                "length_ratio": r["length_ratio"],
                "converged": r["converged_step"] is not None,
            }
        )
plans = pd.DataFrame(rows)
table = plans.groupby(["set", "file", "preset"]).agg(
    runs=("path_found", "size"), path_found=("path_found", "mean"),
    median_ratio=("length_ratio", "median"), converged=("converged", "mean")).round(3)
print(table.to_string())
# One curve per file; docs/results/README.md says which preset and commit each file holds.
fig, ax = plt.subplots(figsize=(6, 3.5))
for (s, f), g in plans.dropna(subset=["length_ratio"]).groupby(["set", "file"]):
    ax.plot(np.sort(g["length_ratio"]), np.arange(1, len(g) + 1) / len(g), drawstyle="steps-post", label=f"{s}: {f}")
ax.set_xlabel("length ratio (blob / geodesic optimum)")
ax.set_ylabel("share of queries with a path")
ax.legend(fontsize=5)
plt.show()
