"""The commands whose work is a study: ``reproduce``, ``bench``, ``sweep``, ``study`` and ``tune``.
Their modules import JAX, so each is imported only when its command runs, and ``--help`` and
bad arguments answer at once."""
from __future__ import annotations

from .common import int_arg, lazy, output_flags


def add_parser(sub):
    # The commands below live in modules that import JAX: they are imported only when run,
    # so that --help and bad arguments answer at once.
    r = sub.add_parser("reproduce", help="reproduce a figure of the paper (fig1..fig8, or all)")
    r.add_argument("figure", help="fig1 .. fig8, or all")
    r.add_argument("--seeds", type=int_arg, default=None, help="seeds per figure (default 16; 2 with --quick)")
    r.add_argument("--quick", action="store_true", help="fewer seeds, for a quick check of every figure")
    r.add_argument("--smoke", action="store_true", help="100 steps per figure: checks the pipeline only")
    output_flags(r, required=False, restart=False,
                 help="output folder (default results/repro, results/repro-quick with --quick)")
    r.set_defaults(func=lazy("studies.reproduce", "_cmd"))

    b = sub.add_parser("bench", help="throughput benchmark (agent-steps/s)")
    bench_arguments(b)
    b.set_defaults(func=lazy("studies.benchmark", "run"))

    w = sub.add_parser("sweep", help="run a parameter sweep from a TOML spec")
    w.add_argument("spec", help="sweep spec (TOML): arena, steps, seeds, [params], [grid] and/or [random]")
    w.add_argument("--chunk", type=int_arg, help="runs per compiled batch (default: from memory_gb)")
    output_flags(w, restart=False, help="output folder (an interrupted sweep resumes there)")
    w.set_defaults(func=lazy("studies.sweep", "_cmd"))

    t = sub.add_parser("study", help="seed-to-seed variability of a sweep's metrics (t and BCa intervals)",
                       epilog="example: physarum-jax study results/sweep_fig1/results.csv --width 0.01")
    t.add_argument("results", help="results.csv of a sweep, or a sweep spec (.toml) to run first")
    t.add_argument("--out", help="output folder (needed when running a spec)")
    t.add_argument("--width", type=float, help="target CI width (default 10 %% of each mean)")
    t.add_argument("--level", type=float, default=0.95, help="confidence level of the intervals")
    t.add_argument("--metric", action="append", help="metric column(s); default all")
    t.set_defaults(func=lazy("studies.variability", "_cmd"))

    u = sub.add_parser("tune", help="evolution-strategies tuning of parameters (evosax), resumable")
    u.add_argument("spec", help="tuning spec (TOML): arena, steps, strategy, generations, [tune] ranges")
    output_flags(u)
    u.set_defaults(func=lazy("studies.tune", "_cmd"))


def bench_arguments(ap):
    """The benchmark's options (``physarum-jax bench``)."""
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats, batch 8 only")
    ap.add_argument("--json", help="write results to this file")
    ap.add_argument("--cases", default="a,b,c", help="comma list of a, b, c, gpu, run")
    ap.add_argument("--claims", default="scatter,sort", help="comma list of scatter, sort")
