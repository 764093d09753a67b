"""Tuning against the defaults and against random search, arena by arena.

    python experiments/tuning.py --arenas fig1,gen:rooms:0,gen:pillars:1 [--strategy cma_es]
        [--steps 3000] [--generations 6] [--population-size 6] [--seeds 2] [--heldout 16]
        [--test-seed 100] [--pool] [--best-rule pooled|every_arena] [--space NAME=LO:HI ...]
        [--out results/tuning.json]

For each training arena (a figure's name, or ``gen:KIND:SEED`` from physarum_jax.planner.generate,
written to a PNG beside the output), the same tuning spec runs with ``--strategy`` and with
``random_search``, on the same budget of runs. Both are then compared on the same held-out
seeds: the strategy's best against the defaults, and against random search's best, by paired
differences of the objective (objective.py) with 95 % t-intervals. For a generated training
arena ``gen:KIND:SEED`` the defaults and the strategy's best then run on ``gen:KIND:TEST``
(``--test-seed``), an arena of the same kind never used in tuning, on the same number of
held-out seeds. The final blobs of the first 4 held-out seeds, defaults above best, go to
``<out>_arenas/<arena>_final.png``.  With ``--pool`` the arenas are tuned together instead (every
candidate runs on each, the objective pooled over arenas and seeds), and the tuned point is
tested on the unseen arenas of the generated ones' kinds, pooled likewise, with each arena's
figures beside them (``per_arena``). Resumes from ``--out`` arena by arena, and within an
arena from each tuning run's checkpoint.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    from physarum_jax.cli.main import host_devices
    host_devices()   # one XLA:CPU device per core, as the CLI does, so each generation's batch fills the cores

SPEC = """arena = {arena}
steps = {steps}
strategy = "{strategy}"
generations = {generations}
population_size = {population_size}
seeds = {seeds}
validation_seeds = {validation}
heldout_seeds = {heldout}
best_rule = "{best_rule}"
seed = {seed}
[tune]
{space}
"""
# The space tuned unless --space says otherwise: the two sensing parameters of tune_fig1.toml.
SPACE = ("sensor_offset=3:15", "rotation_angle=15:75")


def space_lines(items):
    """The spec's [tune] lines for ``NAME=LO:HI`` items (each starts at its default: the spec
    loader fills in ``init`` and checks the name and the range)."""
    from physarum_jax.model.params import PAPER_DEFAULTS
    lines = []
    for item in items:
        name, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            lo, hi = float(lo), float(hi)
        except ValueError:
            lo = None
        if name not in PAPER_DEFAULTS or lo is None:
            raise SystemExit(f"tuning: --space {item!r}: expected NAME=LO:HI with a parameter name of params.py")
        lines.append(f"{name} = {{ lo = {lo}, hi = {hi} }}")
    return "\n".join(lines)


def arena_file(name, folder):
    """The PNG of a figure arena or of a generated one (written into ``folder``)."""
    from physarum_jax.studies.reproduce import arena_path
    if not name.startswith("gen:"):
        return arena_path(name)
    from PIL import Image

    from physarum_jax.model.arena import HABITABLE, OBSTACLE, SOURCE, WALL
    from physarum_jax.planner.generate import generate
    _, kind, seed = name.split(":")
    k = generate(kind, int(seed))
    grey = np.zeros(k.shape, np.uint8)
    for code, value in ((HABITABLE, 0), (WALL, 100), (OBSTACLE, 190), (SOURCE, 255)):
        grey[k == code] = value
    path = folder / f"gen_{kind}_{seed}.png"
    Image.fromarray(grey).save(path)
    if kind == "obstacles":
        path.with_suffix(".toml").write_text('[arena]\nobstacle_mode = "exposure"\n')
    return path


def look(arena, finals, path, seeds=4):
    """The final blobs of the first ``seeds`` held-out seeds, one row per labelled point."""
    from physarum_jax.io import save_image
    from physarum_jax.runs.viz import frame_rgb, label, montage, upscale
    scale = max(1, 240 // max(arena.kind.shape))
    panels = [label(upscale(frame_rgb(arena.kind, occ), scale), f"{name} seed {i}")
              for name, occs in finals.items() for i, occ in enumerate(occs[:seeds])]
    save_image(path, montage(panels, seeds))


def tune_one(spec_path):
    """Tune one spec, checkpointing every generation beside it (an interrupted run resumes)."""
    from physarum_jax.studies.tune import Tuner, load_tune_spec
    t = Tuner(load_tune_spec(spec_path))
    state, record = t.run(progress=True, checkpoint=spec_path.with_suffix(".checkpoint"))
    return t, state, record


def main(argv=None):
    from physarum_jax.studies.tune import BEST_RULES
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arenas", default="fig1")
    ap.add_argument("--strategy", default="cma_es")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--generations", type=int, default=6)
    ap.add_argument("--population-size", type=int, default=6)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--validation", type=int, default=4)
    ap.add_argument("--heldout", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--test-seed", type=int, default=100)
    ap.add_argument("--pool", action="store_true", help="tune once on all the arenas together")
    ap.add_argument("--space", nargs="+", default=list(SPACE), metavar="NAME=LO:HI",
                    help="the parameters tuned, each from its default within [LO, HI]")
    ap.add_argument("--best-rule", choices=BEST_RULES, default="pooled",
                    help="the tuning spec's best_rule (physarum_jax.studies.tune): with every_arena a pooled best "
                         "must also be no worse than the defaults on each training arena")
    ap.add_argument("--retest", metavar="FILE",
                    help="tune nothing: run each row of FILE (this script's output) on gen:KIND:TEST "
                         "(--test-seed), the defaults against that row's best, as its test is run")
    ap.add_argument("--out", default="results/tuning.json")
    a = ap.parse_args(argv)
    from physarum_jax.io import write_json
    from physarum_jax.stats.report import json_safe
    from physarum_jax.studies.tune_record import compare
    from physarum_jax.studies.variability import t_interval
    out = Path(a.out)
    work = out.parent / (out.stem + "_arenas")
    work.mkdir(parents=True, exist_ok=True)
    results = json.loads(out.read_text())["results"] if out.exists() else []
    done = {r["arena"] for r in results}
    names = a.arenas.split(",")
    # One tuning per arena, or with --pool one tuning on all of them together.
    groups = [(f"pool:{a.arenas}", names)] if a.pool else [(n, [n]) for n in names]

    def spec_file(path, arenas, strategy):
        files = [str(arena_file(n, work).resolve()) for n in arenas]
        path.write_text(SPEC.format(arena=json.dumps(files[0] if len(files) == 1 else files), steps=a.steps,
                                    strategy=strategy, generations=a.generations, population_size=a.population_size,
                                    seeds=a.seeds, validation=a.validation, heldout=a.heldout, seed=a.seed,
                                    best_rule=a.best_rule, space=space_lines(a.space)))
        return path

    def looks(tuner, finals, labels, stem):
        for i, name in enumerate(stem):
            look(tuner.arenas[i], {k: finals[k][i] for k in labels}, work / f"{name.replace(':', '_')}_final.png")

    def test_row(arenas, best_of, tag):
        """The defaults against a best point (a function of the test tuner) on the unseen arenas
        of the generated ones' kinds; None where there are none."""
        tests = [f"gen:{n.split(':')[1]}:{a.test_seed}" for n in arenas if n.startswith("gen:")]
        if not tests:
            return None
        from physarum_jax.studies.tune import Tuner, load_tune_spec
        tt = Tuner(load_tune_spec(spec_file(work / f"{tag}_test.toml", tests, a.strategy)))
        finals = {}
        th = tt.heldout({"defaults": tt.z0, "best": best_of(tt)}, finals)
        looks(tt, finals, ("defaults", "best"), tests)
        test = {"arena": ",".join(tests), "heldout": th, "comparison": compare(th)}
        d = test["comparison"]["best_minus_defaults"]
        print(f"  test {test['arena']}: defaults {th['defaults']['objective_mean']:.4f} "
              f"({th['defaults']['path_found_fraction']:.2f} found), best {th['best']['objective_mean']:.4f} "
              f"({th['best']['path_found_fraction']:.2f} found); best - defaults {d['mean']:+.4f} "
              f"[{d['lo']:+.4f}, {d['hi']:+.4f}]", flush=True)
        return test

    if a.retest:
        for old in json.loads(Path(a.retest).read_text())["results"]:
            if old["arena"] in done:
                continue
            params = old["heldout"]["best"]["params"]
            arenas = old["arena"].removeprefix("pool:").split(",")
            t0 = time.perf_counter()
            test = test_row(arenas, lambda tt: tt.to_point(params),
                            "retest_" + old["arena"].replace(":", "_").replace(",", "+"))
            results.append({"arena": old["arena"], "retest_of": a.retest, "best_params": params, "test": test,
                            "wall_s": time.perf_counter() - t0})
            write_json(out, json_safe({"command": " ".join(sys.argv), "results": results}))
        return

    for name, arenas in groups:
        if name in done:
            continue
        t0 = time.perf_counter()
        tag = "pool" if a.pool else name.replace(":", "_")
        tuned = {s: tune_one(spec_file(work / f"{tag}_{s}.toml", arenas, s)) for s in (a.strategy, "random_search")}
        t, state, record = tuned[a.strategy]
        rs, rs_state, rs_record = tuned["random_search"]
        best = np.asarray(record["best"]["z"], np.float32)
        finals = {}
        held = t.heldout({"defaults": t.z0, "best": best,
                          "random_search": np.asarray(rs_record["best"]["z"], np.float32)}, finals)
        looks(t, finals, ("defaults", "best"), arenas)
        cmp = compare(held)
        best_vs_rs = t_interval(np.asarray(held["best"]["objective"]) - np.asarray(held["random_search"]["objective"]))
        row = {"arena": name, "strategy": a.strategy, "runs_per_strategy": record["evaluations"],
               "heldout": held, "comparison": cmp,
               "best_minus_random_search": dict(zip(("mean", "lo", "hi"), best_vs_rs)),
               "history": record["history"], "random_search_history": rs_record["history"]}
        d = cmp["best_minus_defaults"]
        print(f"{name}: defaults {held['defaults']['objective_mean']:.4f}, best {held['best']['objective_mean']:.4f} "
              f"{held['best']['params']}, random search {held['random_search']['objective_mean']:.4f}; "
              f"best - defaults {d['mean']:+.4f} [{d['lo']:+.4f}, {d['hi']:+.4f}], "
              f"best - random {best_vs_rs[0]:+.4f} [{best_vs_rs[1]:+.4f}, {best_vs_rs[2]:+.4f}]", flush=True)
        test = test_row(arenas, lambda tt: best, tag)
        if test:
            row["test"] = test
        row["wall_s"] = time.perf_counter() - t0
        results.append(row)
        write_json(out, json_safe({"command": " ".join(sys.argv), "results": results}))


if __name__ == "__main__":
    main()
