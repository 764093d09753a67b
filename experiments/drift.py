"""Drift of the parallel claim from Jones's sequential update, arena by arena.

    python experiments/drift.py [--arenas fig1,...,gen:rooms:0,map:arena2] [--seeds 8]
        [--variants seq,par] [--every-frac 0.025] [--out docs/results/drift.json]

Each variant runs the same seeds on each arena: the figure arenas at their figure's length,
generated arenas (``gen:KIND:SEED``, physarum_jax.planner.generate) and Moving AI maps
(``map:NAME``, from benchmarks/movingai, with the query of ``MAP_QUERIES``) for
``--gen-steps``.  Variants:

- ``seq``: the sequential engine (reference.py, compiled); ``seq:vacated=closed`` and
  ``seq:adapt=parallel`` take one parallel mechanism into it;
- ``par``: the JAX model at its defaults; ``par:rounds=R``, ``removal=parallel`` and
  ``edge=mirror`` set those ``Static`` fields (options joined by ``+``).

For each (arena, variant): mean population at 25/50/75/100 % of the run, the population
half-life (first step at which the mean falls to half, interpolated between snapshots), the
fraction of successful moves, the path-found and single-path fractions at the last snapshot,
and the median readout ``length_ratio``.  Prints a Markdown table; writes JSON.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "movingai"
# A long query across arena2 (x, y cells).
MAP_QUERIES = {"arena2": ((238, 56), (159, 124))}


def load(name):
    """(arena, steps, pair, after, wall_depth) for an arena name."""
    from physarum_jax.model.arena import load_arena
    from physarum_jax.planner.generate import generated_arena
    from physarum_jax.planner.movingai import map_arena
    if name.startswith("gen:"):
        _, kind, seed = name.split(":")
        return generated_arena(kind, int(seed)), None, (0, 1), 0, 1
    if name.startswith("map:"):
        m = name[4:]
        s, g = MAP_QUERIES[m]
        return map_arena(BENCH / f"{m}.map", s, g), None, (0, 1), 0, 1
    from physarum_jax.studies.reproduce import FIGURES, arena_path
    fig = FIGURES[name]
    return load_arena(arena_path(fig.arena)), fig.steps, fig.pair, fig.after, fig.wall_depth


def parse_variant(text):
    kind, _, rest = text.partition(":")
    opts = dict(kv.split("=") for kv in rest.split("+") if kv)
    return kind, opts


def run_variant(name, variant, seeds, steps, every, workers):
    from physarum_jax.model.step import Model
    from physarum_jax.runs.batch import run_batch
    from physarum_jax.runs.reference import run_sequential
    arena, _, _, _, wd = load(name)
    kind, opts = parse_variant(variant)
    if kind == "seq":
        return run_sequential(arena, seeds, steps, every, wall_depth=wd, workers=workers, **opts)
    static = {"claim_rounds": int(opts["rounds"])} if "rounds" in opts else {}
    for k in ("edge", "removal"):
        if k in opts:
            static[k] = opts[k]
    model = Model.build(arena, wall_depth=wd, **static)
    return run_batch(model, model.params(), seeds, steps, every, chunk_steps=max(every, steps // 4))


def summarise(res, arena, pair, after):
    import numpy as np

    from physarum_jax.stats.metrics import ArenaOptimum
    from physarum_jax.stats.report import seed_metrics
    pop = res.population.mean(0)
    t = res.t
    q = {f"pop_{p}": float(pop[int(round(p / 100 * (len(t) - 1)))]) for p in (25, 50, 75, 100)}
    half = pop[0] / 2
    hl = None
    below = np.flatnonzero(pop <= half)
    if below.size:
        k = below[0]
        hl = float(t[k - 1] + (t[k] - t[k - 1]) * (pop[k - 1] - half) / (pop[k - 1] - pop[k]))
    rows = seed_metrics(res, ArenaOptimum(arena), pair, after, network=False)
    ratios = [r.get("readout_length_ratio") for r in rows]
    ratios = [x for x in ratios if x is not None]
    return {
        **q,
        "pop_0": float(pop[0]),
        "half_life": hl,
        "moved_fraction": float(res.moved[:, 1:].mean()),
        "path_found": float(np.mean([bool(r.get("path_found")) for r in rows])),
        "single_path": float(np.mean([bool(r.get("single_path")) for r in rows])),
        "median_readout_ratio": float(np.median(ratios)) if ratios else None,
        "median_final_width": float(np.median([r["width"] if r.get("width") is not None else np.inf for r in rows])),
        "readout_fraction": float(np.mean([r.get("readout_step") is not None for r in rows])),
        "population_mean": pop.tolist(),
        "t": t.tolist(),
    }


def table(results):
    head = ("| arena | agents | steps | engine | pop 25 % | 50 % | 75 % | 100 % | half-life | moved | "
            "path found | single path | readout ratio |")
    out = [head, "|" + "---|" * 13]
    for r in results:
        s = r["summary"]
        f = lambda x, d=0: "–" if x is None else f"{x:,.{d}f}"  # noqa: E731
        out.append(f"| {r['arena']} | {int(s['pop_0']):,} | {r['steps']:,} | {r['variant']} | {f(s['pop_25'])} | "
                   f"{f(s['pop_50'])} | {f(s['pop_75'])} | {f(s['pop_100'])} | {f(s['half_life'])} | "
                   f"{s['moved_fraction']:.3f} | {s['path_found']:.2f} | {s['single_path']:.2f} | "
                   f"{f(s['median_readout_ratio'], 3)} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arenas", default="fig1,fig2,fig3,fig4,fig5,fig6,fig7,fig8,gen:rooms:0,gen:pillars:1,map:arena2")
    ap.add_argument("--variants", default="seq,par")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=None, help="override every arena's length")
    ap.add_argument("--gen-steps", type=int, default=8000, help="length for generated arenas and maps")
    ap.add_argument("--every-frac", type=float, default=0.025, help="snapshot interval as a fraction of the run")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="processes for sequential seeds")
    ap.add_argument("--out", default="docs/results/drift.json")
    a = ap.parse_args(argv)
    from physarum_jax.io import write_json
    from physarum_jax.stats.report import json_safe
    results = []
    out = Path(a.out)
    if out.exists():   # resume: keep what was done
        results = json.loads(out.read_text())["results"]
    done = {(r["arena"], r["variant"], r["seeds"]) for r in results}
    for name in a.arenas.split(","):
        arena, steps, pair, after, _ = load(name)
        steps = a.steps or steps or a.gen_steps
        # The largest snapshot interval that divides the run and is at most every_frac of it.
        every = max([d for d in range(1, max(1, int(steps * a.every_frac)) + 1) if steps % d == 0])
        for v in a.variants.split(","):
            if (name, v, a.seeds) in done:
                continue
            t0 = time.perf_counter()
            res = run_variant(name, v, list(range(a.seeds)), steps, every, a.workers)
            wall = time.perf_counter() - t0
            s = summarise(res, arena, pair, after)
            results.append({"arena": name, "variant": v, "seeds": a.seeds, "steps": steps, "every": every,
                            "wall_s": wall, "summary": s})
            print(f"{name} {v}: half-life {s['half_life']}, pop {s['pop_25']:.0f}/{s['pop_50']:.0f}/"
                  f"{s['pop_75']:.0f}/{s['pop_100']:.0f}, moved {s['moved_fraction']:.3f}, "
                  f"ratio {s['median_readout_ratio']}, {wall:.0f} s", flush=True)
            write_json(out, json_safe({"command": " ".join(sys.argv), "results": results}))
    print(table(results))


if __name__ == "__main__":
    main()
