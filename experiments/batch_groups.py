"""A batch on the host devices, timed two ways in one process: in the groups that run_batch
makes (on several CPU devices, one run per device, the groups in turn) and as one call of
batch / devices vmapped runs per device; with a single run beside them.

    python experiments/batch_groups.py [--batch 8] [--repeats 8] [--out FILE.json]

The benchmark's case (c) arena (200x200, 24,000 agents), 100 steps per repeat, every
mechanism on (physarum_jax.studies.benchmark.prepare_case).  The three take turns in each round, the
order reversed every other round, so the machine's drift falls on all of them alike.  Run it
through the CLI's device split: ``--host-devices`` is set here to the core count, as
``physarum-jax`` does.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics

from physarum_jax.cli.main import host_devices


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    host_devices()
    import jax

    from physarum_jax.runs.manifest import environment
    from physarum_jax.studies.benchmark import bench_arena, prepare_case
    arena = bench_arena(200, 24000)
    ndev = jax.device_count()
    cases = {"groups": prepare_case(arena, args.batch, "scatter", 100),
             "one_call": prepare_case(arena, args.batch, "scatter", 100, group=args.batch),
             "single": prepare_case(arena, 1, "scatter", 100)}
    rates = {k: [] for k in cases}
    for i in range(args.repeats):
        order = list(cases) if i % 2 == 0 else list(cases)[::-1]
        for k in order:
            rates[k].append(cases[k][0]()[0])
    env = environment()
    out = {"batch": args.batch, "host_devices": ndev, "cores": os.cpu_count(), "repeats": args.repeats,
           "commit": env["git_commit"], "jax": env["versions"]["jax"], "cpu": env["cpu"],
           **{k: {"group": cases[k][1]["group"], "devices": cases[k][1]["devices"],
                  "median_agent_steps_per_s": statistics.median(r), "repeat_rates": r} for k, r in rates.items()}}
    print(json.dumps({k: (round(v["median_agent_steps_per_s"] / 1e6, 2) if isinstance(v, dict) else v)
                      for k, v in out.items()}))
    if args.out:
        from physarum_jax.io import write_json
        write_json(args.out, out)


if __name__ == "__main__":
    main()
