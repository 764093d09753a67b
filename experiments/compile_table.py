"""The cold first run's programs: for each, trace, lower and compile time, size, and the peak
resident memory while it compiles.

    python experiments/compile_table.py [--out docs/results/compile_cold_quickstart.json]
        [-- RUN ARGS ...]   (default: the README's quickstart, run arenas/fig1.png --steps 5000 --seeds 4)

The run uses a fresh, empty program store (``PHYSARUM_JAX_CACHE`` in a temporary folder), so
every program is traced, lowered and compiled as on a new machine.  Each program the store
compiles (compile_cache.compiled) is timed in its three phases; a thread samples the process's
resident memory every 5 ms while a program compiles.  Prints a table and writes every row with
the command's wall time and the machine's conditions (manifest.environment).
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[1]


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


class PeakRSS:
    """The largest resident memory sampled while the block runs."""

    def __enter__(self):
        self.peak, self.peak_at, self._stop = rss_mb(), time.perf_counter(), threading.Event()
        self._t = threading.Thread(target=self._sample, daemon=True)
        self._t.start()
        return self

    def _sample(self):
        while not self._stop.wait(0.005):
            r = rss_mb()
            if r > self.peak:
                self.peak, self.peak_at = r, time.perf_counter()

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, rss_mb())


def instrument(rows):
    """Time every program compile_cache compiles: trace, lower, compile, its size."""
    import jax

    from physarum_jax.runs import compile_cache

    def trace_and_lower(fn, args, name):
        import functools
        named = functools.wraps(fn)(lambda *a: fn(*a))
        named.__name__ = named.__qualname__ = name
        t0 = time.perf_counter()
        traced = jax.jit(named).trace(*args)
        t1 = time.perf_counter()
        lowered = traced.lower()
        t2 = time.perf_counter()
        row = {"program": name, "trace_s": t1 - t0, "lower_s": t2 - t1,
               "shapes": [list(x.shape) for x in jax.tree_util.tree_leaves(args)][:3]}
        rows.append(row)
        real_compile = lowered.compile

        def compile_timed(*a, **kw):
            with PeakRSS() as m:
                t = time.perf_counter()
                exe = real_compile(*a, **kw)
                row["compile_s"] = time.perf_counter() - t
                row["compile_window"] = (t, t + row["compile_s"])
            row["peak_rss_mb"] = m.peak
            try:
                row["hlo_kb"] = len(lowered.as_text()) / 1024
            except Exception:
                row["hlo_kb"] = None
            return exe
        lowered.compile = compile_timed
        return lowered

    compile_cache.trace_and_lower = trace_and_lower


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "compile_cold_quickstart.json"))
    ap.add_argument("run", nargs="*", default=None)
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="physarum-compile-table-"))
    os.environ["PHYSARUM_JAX_CACHE"] = str(work / "cache")   # an empty store: a new machine
    run = args.run or ["run", str(ROOT / "arenas" / "fig1.png"), "--steps", "5000", "--seeds", "4"]
    rows = []
    instrument(rows)
    from physarum_jax.cli.main import main as cli
    with PeakRSS() as whole:
        t0 = time.perf_counter()
        rc = cli([*run, "--out", str(work / "out"), "--quiet"])
        wall = time.perf_counter() - t0
    from physarum_jax.runs.manifest import environment
    head = ("| program | arguments (first leaves) | trace s | lower s | compile s | HLO text KB | "
            "peak RSS while compiling, MB |")
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        lines.append(f"| `{r['program']}` | {r['shapes']} | {r['trace_s']:.2f} | {r['lower_s']:.2f} | "
                     f"{r.get('compile_s', float('nan')):.2f} | {r.get('hlo_kb') or float('nan'):.0f} | "
                     f"{r.get('peak_rss_mb', float('nan')):,.0f} |")
    total = {k: sum(r.get(k, 0.0) for r in rows) for k in ("trace_s", "lower_s", "compile_s")}
    # When the whole run's peak came: inside which program's compile, or outside every one.
    during = [r["program"] for r in rows if "compile_window" in r and
              r["compile_window"][0] <= whole.peak_at <= r["compile_window"][1]]
    peak_when = {"seconds_after_start": whole.peak_at - t0, "during_compile_of": during[0] if during else None}
    for r in rows:
        r.pop("compile_window", None)
    print("\n".join(lines))
    print(json.dumps({"exit": rc, "wall_s": round(wall, 2), "peak_rss_mb": round(whole.peak), "peak": peak_when,
                      "programs": len(rows),
                      **{k: round(v, 2) for k, v in total.items()}}))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": " ".join(["physarum-jax", *run]), "exit": rc, "wall_s": wall,
                                          "peak_rss_mb": whole.peak, "peak": peak_when, "totals": total,
                                          "programs": rows,
                                          "environment": environment()}, indent=1, default=float))
    return rc


if __name__ == "__main__":
    sys.exit(main())
