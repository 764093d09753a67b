"""Markdown tables for the docs from the JSON that the experiments wrote.

    python experiments/tables.py [--results results] [--tuning results/tuning.json]
"""
import argparse
import json
from pathlib import Path


def fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def bench_table(rows):
    out = [
        "| case | lattice | agents | batch | devices | claim | agent-steps/s (median) | best repeat | compile s | "
        "vs sequential |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["case"] == "run":   # whole runs: run_table
            continue
        best = f"{r['max_agent_steps_per_s'] / 1e6:.2f} M" if "max_agent_steps_per_s" in r else "-"
        # "used of visible" where the process had more devices than the case used
        visible = r.get("host_devices") or int(r.get("machine", "1x").split(", ")[-1].split("x")[0])
        used = r.get("devices", 1)
        devs = f"{used}" if visible == used else f"{used} of {visible}"
        out.append(f"| {r['case']} | {r['lattice']} | {r['agents']} | {r['batch']} | {devs} | {r['claim']} | "
                   f"{r['agent_steps_per_s'] / 1e6:.2f} M | {best} | {r['compile_s']:.1f} | "
                   f"{fmt(r.get('speedup_vs_sequential'), 0)}x |")
    return "\n".join(out)


def run_table(rows):
    """The whole-run rows of a bench JSON (case ``run``), as docs/performance.md shows them."""
    out = ["| run | agents -> final | compaction | wall s | compile s | run s | live agent-steps/s | wall vs off |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["case"] != "run":
            continue
        fin = r["final_population"]
        out.append(f"| {r['figure']}, {r['seeds']} seeds, {r['steps']:,} steps | {r['agents']:,} -> "
                   f"{min(fin):,}-{max(fin):,} | {r['compaction']} | {r['wall_s']:.1f} | {r['compile_s']:.1f} | "
                   f"{r['run_s']:.1f} | {r['live_agent_steps_per_s'] / 1e6:.1f} M | {fmt(r.get('wall_vs_off'), 2)} |")
    return "\n".join(out)


def geodesic_table(g):
    out = ["| map | queries | metric | max error | mean rel. error | time per query |", "|---|---|---|---|---|---|"]
    for name, r in g.get("octile", {}).items():
        out.append(
            f"| {name} | {r['queries']} | octile | {r['max_abs_err']:.1e} (abs) | - | {r['s_per_query'] * 1e3:.1f} ms |"
        )
    for name, r in g.get("euclidean", {}).items():
        out.append(f"| {name} | {r['queries']} | Euclidean vs Polyanya | {100 * r['max_rel_err']:.3f} % (rel) | "
                   f"{100 * r['mean_rel_err']:.4f} % | {r['s_per_query'] * 1e3:.0f} ms (+{r['build_s']:.1f} s build) |")
    return "\n".join(out)


def _summaries(d):
    """figure name -> summary dict, from results/repro/figN/summary.json or docs/results/repro/figN.json."""
    out = {}
    for p in sorted(d.iterdir()):
        f = p / "summary.json" if p.is_dir() else p
        if f.exists() and f.suffix == ".json":
            out[p.stem if not p.is_dir() else p.name] = json.loads(f.read_text())
    return out


def repro_table(d):
    out = ["| figure | seeds | path found | single path | no-loop path | median ratio | loops (>=1) | other |",
           "|---|---|---|---|---|---|---|---|"]
    for fig, s in _summaries(d).items():
        for label in ("readout", "final"):
            o = s[label]
            other = []
            if "all_connected_fraction" in s and label == "final":
                other.append(
                    f"all 4 connected {fmt(s['all_connected_fraction'], 2)}, "
                    f"network/MST {fmt(s['median_network_ratio'], 3)}"
                )
            if "arms" in s and label == "final":
                arms = [s["arms"][k] for k in ("off", "on", "stronger")]
                other.append(
                    "at the last step, arms off/on/stronger: clearance mean "
                    + "/".join(fmt(a["median_clearance_mean"], 2) for a in arms)
                    + ", min "
                    + "/".join(fmt(a.get("median_clearance_min"), 2) for a in arms)
                    + f" (rises strictly: {fmt(s['clearance_rises_strictly'])}; "
                    + f"in {fmt(s['seeds_clearance_rising'], 2)} of seeds), path found "
                    + "/".join(fmt(a["path_found_fraction"], 2) for a in arms)
                )
            if "solid_baseline" in s:
                b = s["solid_baseline"][label]
                other.append(
                    f"solid baseline: no-loop path {fmt(b['no_loop_path_fraction'], 2)}, "
                    f"loops {fmt(b['loops_fraction'], 2)}, ratio {fmt(b['median_length_ratio'])}"
                )
            out.append(
                f"| {fig} ({label}) | {o['seeds']} | {fmt(o['path_found_fraction'], 2)} | "
                f"{fmt(o['single_path_fraction'], 2)} | {fmt(o['no_loop_path_fraction'], 2)} | "
                f"{fmt(o['median_length_ratio'])} | {fmt(o['loops_fraction'], 2)} | {'; '.join(other)} |"
            )
    return "\n".join(out)


ABBREV = {"sensor_offset": "SO", "rotation_angle": "RA", "sensor_angle": "SA"}   # the paper's names


def tuning_table(d):
    """One row per training arena of experiments/tuning.py, and one per test arena."""
    names = list(d["results"][0]["heldout"]["best"]["params"])
    out = [
        "| arena | set | defaults: objective, found, ratio | tuned: objective, found, ratio | "
        "random search: objective, found | tuned - defaults [95 %] | tuned - random search [95 %] | tuned values "
        f"({', '.join(ABBREV.get(n, n) for n in names)}) |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def found(h):
        n = len(h["objective"])
        return f"{round(n * h['path_found_fraction'])}/{n}"

    def pt(h):
        return f"{fmt(h['objective_mean'])}, {found(h)}, {fmt(h['median_length_ratio'])}"

    def iv(c):
        return f"{c['mean']:+.3f} [{c['lo']:+.3f}, {c['hi']:+.3f}]"
    for r in d["results"]:
        h, p = r["heldout"], r["heldout"]["best"]["params"]
        out.append(f"| `{r['arena']}` | training | {pt(h['defaults'])} | {pt(h['best'])} | "
                   f"{fmt(h['random_search']['objective_mean'])}, {found(h['random_search'])} | "
                   f"{iv(r['comparison']['best_minus_defaults'])} | {iv(r['best_minus_random_search'])} | "
                   f"{', '.join(f'{p[n]:.2f}' for n in names)} |")
        if "test" in r:
            t = r["test"]["heldout"]
            out.append(f"| `{r['test']['arena']}` | test | {pt(t['defaults'])} | {pt(t['best'])} | - | "
                       f"{iv(r['test']['comparison']['best_minus_defaults'])} | - | (from `{r['arena']}`) |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default="results")
    ap.add_argument("--tuning", help="print only the tuning table of this experiments/tuning.py JSON")
    a = ap.parse_args()
    if a.tuning:
        print(tuning_table(json.loads(Path(a.tuning).read_text())))
        return
    r = Path(a.results)
    for f in sorted(r.glob("bench*.json")):
        rows = json.loads(f.read_text())
        tables = [t(rows) for t, want in ((bench_table, False), (run_table, True))
                  if any((r["case"] == "run") == want for r in rows)]
        print(f"\n{f}:\n" + "\n\n".join(tables))
    if (r / "geodesic.json").exists():
        print("\n" + geodesic_table(json.loads((r / "geodesic.json").read_text())))
    if (r / "tuning.json").exists():
        print("\n" + tuning_table(json.loads((r / "tuning.json").read_text())))
    if (r / "repro").exists():
        print("\n" + repro_table(r / "repro"))


if __name__ == "__main__":
    main()
