"""Throughput benchmark: agent-steps per second of the full model, every mechanism on.

    physarum-jax bench [--quick] [--json FILE] [--cases a,b,c,gpu,run] [--claims scatter,sort]

Cases: (a) one run, 416x416 lattice, 70k agents; (b) one run, 200x200, 24k agents;
(c) batches of 8 and 32 seeds on 200x200 with 24k agents, run as ``run_batch`` runs them (on
several CPU devices, groups of one run per device in turn; elsewhere one vmapped batch); each
with the scatter-min and the sort-and-claim kernels.  Every case is compiled first; then each of the repeats runs
every case once, in turn, and a case's figure is its median.  Each repeat starts from the same initial blob and runs
``steps`` steps (projection, claim, sensing, diffusion, division every 10 and removal every 2
steps, the blob shrinking); agent-steps count the agents alive at each step.  Compile time
is measured separately.  The sequential engine (reference.py, numba) is timed on case (b)'s arena,
300 steps from the same initial blob, as one more case in each round.

Case ``run`` times whole runs as a user makes them (``run_batch`` with frames, 1,000-step
chunks): Fig. 1 (4 seeds, 5,000 steps) and Fig. 7 (4 seeds, 17,000 steps), with compaction on
and off, interleaved in one process after one warm-up run of each (so the compilation cache is
warm, as for a user repeating a command).  Agent-steps are counted over live agents, from the
populations at the snapshots.
"""
from __future__ import annotations

import json
import platform
import statistics
import time

from PIL import Image, ImageDraw
import jax
import numpy as np

from ..errors import InputError
from ..io import write_json
from ..model.arena import arena_from_masks, classify, load_arena
from ..model.step import Model
from ..runs.batch import divisor_at_most, group_size_for, run_batch
from ..runs.compile_cache import forget_loaded
from ..runs.manifest import environment
from ..runs.programs import Batch
from ..runs.reference import SequentialModel, has_compiler
from ..runs.sharding import stack_params
from .reproduce import arena_path


def bench_arena(size, agents):
    """A polygonal room of ``size`` px with two sources, holding ``agents`` agents."""
    im = Image.new("L", (size, size), 100)
    d = ImageDraw.Draw(im)
    s = size / 100
    d.polygon(
        [(4 * s, 8 * s), (50 * s, 3 * s), (96 * s, 10 * s), (97 * s, 90 * s), (45 * s, 97 * s), (3 * s, 88 * s)], fill=0
    )
    d.polygon([(48 * s, 3 * s), (54 * s, 3 * s), (52 * s, 55 * s), (50 * s, 55 * s)], fill=100)
    for x, y in ((12 * s, 50 * s), (88 * s, 50 * s)):
        d.ellipse([x - 2, y - 2, x + 2, y + 2], fill=255)
    return arena_from_masks(classify(np.asarray(im)), f"bench{size}", population=agents)


def prepare_case(arena, batch, claim, steps, group=None):
    """Compile one case and return (repeat, info): ``repeat()`` times one repeat and returns
    its agent-steps per second and mean number of agents alive.

    ``group``: runs per compiled call, the groups run in turn.  By default the groups that
    run_batch makes (batch.group_size_for): on several CPU devices one run per device
    (docs/performance.md, *Where the time goes*), so the figure is what a
    user's batch gets; elsewhere the whole batch at once.  Each call is sharded over as many
    devices as divide its group."""
    model = Model.build(arena, claim=claim)
    every = 10
    if group is None:
        group = group_size_for(batch, jax.device_count(), jax.devices()[0].platform)
    group = divisor_at_most(batch, group)
    ndev = divisor_at_most(group, jax.device_count())
    params, axes = stack_params([model.params()] * group)
    runner = Batch(model, axes, every, steps // every, frames=False, n_devices=ndev)
    t0 = time.perf_counter()
    starts = []
    for lo in range(0, batch, group):
        keys = runner.keys(list(range(lo, lo + group)))
        starts.append((runner.place(runner.init(keys[0], params), runner.state_axes), runner.place(keys[1], 0)))
    jax.block_until_ready(runner.advance(*starts[0]))
    info = {"compile_s": time.perf_counter() - t0, "devices": ndev, "group": group, "capacity": model.static.capacity}

    def repeat():
        t = time.perf_counter()
        snaps = []
        for state0, run_key in starts:
            st, sn = runner.advance(state0, run_key)
            jax.block_until_ready(st)
            snaps.append(sn.population)
        dt = time.perf_counter() - t
        pop = np.concatenate([np.asarray(x, float) for x in snaps], axis=1)   # (snapshots, batch), every 10 steps
        return pop.sum() * every / dt, pop.mean() * batch

    return repeat, info


def time_cases(cases, repeats, reference=None):
    """Median rate per case over ``repeats`` rounds; each round runs every case once, so a slow
    phase of a shared machine falls on all cases alike rather than on whichever ran then.
    ``reference``: (arena, steps) of the sequential engine, timed in each round as one more
    case (:func:`time_reference`), its row last."""
    prepared = [prepare_case(*c) for c in cases]
    if reference is not None:
        prepared.append((lambda: (time_reference(*reference), 0.0),
                         {"compile_s": 0.0, "devices": 1, "group": 1, "capacity": 0}))
    timed = [[] for _ in prepared]
    for _ in range(repeats):
        for (repeat, _), t in zip(prepared, timed):
            t.append(repeat())
    out = []
    for (_, info), t in zip(prepared, timed):
        rates = [rate for rate, _ in t]
        out.append({"agent_steps_per_s": statistics.median(rates), "max_agent_steps_per_s": max(rates),
                    "compile_s": info["compile_s"], "devices": info["devices"], "group": info["group"],
                    "repeat_rates": rates,
                    "mean_alive": float(np.mean([a for _, a in t])), "capacity": info["capacity"]})
    return out


def time_reference(arena, steps):
    """Agent-steps/s of the sequential engine (compiled by numba where installed), one core;
    the first step (numba's compile or cache load) is not timed."""
    m = SequentialModel(arena, 0)
    m.step()
    t = time.perf_counter()
    n = 0
    for _ in range(steps):
        n += m.population
        m.step()
    return n / (time.perf_counter() - t)


RUN_CASES = (("fig1", 4, 5000), ("fig7", 4, 17000))


def time_runs(repeats, quick=False):
    """Rows of the whole-run case: per figure and compaction setting, the median over
    ``repeats`` interleaved runs of wall, compile and run seconds and live agent-steps/s.

    Each timed run loads its programs from the store as a new command would (the process's
    own programs are dropped first, compile_cache.forget_loaded); the compacted run is then
    timed once more without that (``in_process_wall_s``), as a sweep's later chunk runs."""
    rows = []
    for name, n_seeds, steps in RUN_CASES:
        if quick:
            steps = steps // 5
        model = Model.build(load_arena(arena_path(name)))
        params, seeds, every = model.params(), list(range(n_seeds)), steps // 50
        timed = {"on": [], "off": []}

        def timed_run(mode):
            t = time.perf_counter()
            res = run_batch(model, params, seeds, steps, every, chunk_steps=1000, compaction=mode == "on")
            return time.perf_counter() - t, res

        for k in range(repeats + 1):          # the first round warms the compilation cache
            for mode in (("on", "off") if k % 2 == 0 else ("off", "on")):
                forget_loaded()
                wall, res = timed_run(mode)
                live = float(res.population[:, 1:].sum() * every)   # agents alive after each step, sampled
                if k:
                    timed[mode].append({"wall_s": wall, **res.timing, "agent_steps": live})
        timed_run("on")                       # this process now holds every bucket's program
        in_process, again = timed_run("on")
        for mode, reps in timed.items():
            med = {f: statistics.median(r.get(f, 0.0) for r in reps) for f in ("wall_s", "compile_s", "run_s")}
            rows.append({"case": "run", "figure": name, "seeds": n_seeds, "steps": steps, "compaction": mode,
                         "agents": model.arena.population, "capacity": model.static.capacity,
                         "repeats": repeats, **med,
                         "live_agent_steps_per_s": reps[0]["agent_steps"] / med["run_s"],
                         "final_population": res.population[:, -1].tolist()})
        on, off = rows[-2], rows[-1]
        on["wall_vs_off"] = on["wall_s"] / off["wall_s"]
        on["in_process_wall_s"], on["in_process_compile_s"] = in_process, again.timing.get("compile_s", 0.0)
    return rows


def run(args):
    """Time the requested cases and the sequential reference; returns the JSON rows."""
    steps, repeats = (50, 3) if args.quick else (100, 5)
    cases = {"a": [("a", 416, 70000, 1)], "b": [("b", 200, 24000, 1)],
             "c": [("c", 200, 24000, 8)] + ([] if args.quick else [("c", 200, 24000, 32)]),
             "gpu": [("gpu", 416, 70000, 64)], "run": []}
    for opt, given, known in (("--cases", args.cases, cases), ("--claims", args.claims, ("scatter", "sort"))):
        bad = [k for k in given.split(",") if k not in known]
        if bad:
            raise InputError(opt, f"unknown {', '.join(map(repr, bad))}; choose from {', '.join(known)}")
    wanted = [c for k in args.cases.split(",") for c in cases[k]]
    dev = jax.devices()[0]
    machine = f"{platform.processor() or platform.machine()}, {jax.device_count()}x {dev.device_kind}"
    env = environment()
    # The conditions of every number: code, versions, processor, date.
    conditions = {"commit": env["git_commit"], "jax": env["versions"]["jax"], "jaxlib": env["versions"]["jaxlib"],
                  "cpu": env["cpu"], "cores": env["cores"], "device_kind": dev.device_kind,
                  "date": time.strftime("%Y-%m-%d", time.gmtime())}
    arenas, plan = {}, []
    for name, size, agents, batch in wanted:
        arena = arenas.setdefault((size, agents), bench_arena(size, agents))
        for claim in args.claims.split(","):
            plan.append(((name, size, agents, batch, claim), (arena, batch, claim, steps)))
    results = []
    if "run" in args.cases.split(","):
        for row in time_runs(1, args.quick):
            row.update(machine=machine, backend=jax.default_backend(), host_devices=jax.device_count(), **conditions)
            results.append(row)
            print(json.dumps(row), flush=True)
    ref_arena = arenas.get((200, 24000)) or bench_arena(200, 24000)
    # The sequential engine takes its turn in every round, so that the ratios to it see the
    # machine's drift as the cases do.
    timed = time_cases([p[1] for p in plan], repeats, reference=(ref_arena, 20 if args.quick else 300))
    for ((name, size, agents, batch, claim), _), r in zip(plan, timed):
        row = {"case": name, "lattice": f"{size}x{size}", "agents": agents, "batch": batch, "claim": claim,
               "steps": steps, "repeats": repeats, "machine": machine, "backend": jax.default_backend(),
               "host_devices": jax.device_count(), **conditions, **r}
        results.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "repeat_rates"}), flush=True)
    ref = timed[-1]["agent_steps_per_s"]
    results.append({"case": "sequential_reference", "lattice": "200x200", "agents": 24000, "batch": 1,
                    "claim": "sequential (numba)" if has_compiler() else "sequential (interpreted)",
                    "agent_steps_per_s": ref, "repeat_rates": timed[-1]["repeat_rates"], "compile_s": 0.0,
                    "machine": machine, **conditions})
    print(json.dumps(results[-1]), flush=True)
    for r in results[:-1]:
        if "agent_steps_per_s" in r:
            r["speedup_vs_sequential"] = r["agent_steps_per_s"] / ref
    if args.json:
        write_json(args.json, results)
    return results
