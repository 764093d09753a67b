"""What a seed ensemble gains: the shortest blob path among K seeds against one seed, and its cost.

    python experiments/seed_ensemble.py docs/results/planner/grow_test_planner.json [--out FILE.json]

Reads the rows of an ``experiments/planner.py`` result with K >= 2 seeds per query.  For each
query it takes the path ratio of every seed alone and the least among them (what ``plan
--pick shortest`` reports), and the cost in agent-steps (the live population summed over the
steps run, from each row's snapshot series).  Prints and writes: the fraction within 5 % of the
optimum and the median ratio for one seed (every seed's row counts once) and for the pick, and
the median cost per query of one seed and of the ensemble (where the rows hold their series).
A query whose seeds all failed
counts as not within 5 % (ratio infinite).
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def agent_steps(row):
    """The live population summed over the steps run (snapshot populations held between snapshots);
    None for rows without a snapshot series."""
    if "series" not in row:
        return None
    t = np.asarray(row["series"]["t"], np.float64)
    pop = np.asarray(row["series"]["population"], np.float64)
    return float(np.sum(pop * np.diff(np.concatenate([[0.0], t]))))


def ratio(row):
    r = row.get("length_ratio")
    return float(r) if row.get("path_found") and r is not None else math.inf


def ensemble(rows):
    by = {}
    for r in rows:
        by.setdefault((r["arena"], r["query"]), []).append(r)
    if min(len(v) for v in by.values()) < 2:
        raise SystemExit("seed_ensemble: every query needs two seeds or more")
    single = np.array([ratio(r) for v in by.values() for r in v])
    picked = np.array([min(ratio(r) for r in v) for v in by.values()])
    spread = [max(x) - min(x) for x in ([ratio(r) for r in v] for v in by.values()) if all(map(math.isfinite, x))]
    cost1 = [agent_steps(r) for v in by.values() for r in v]
    costk = [None if None in c else sum(c) for c in ([agent_steps(r) for r in v] for v in by.values())]
    med = lambda c: None if None in c else float(np.median(c))  # noqa: E731
    return {"queries": len(by), "seeds_per_query": sorted({len(v) for v in by.values()}),
            "one_seed": {"runs": len(single), "within_5pct": float(np.mean(single <= 1.05)),
                         "median_ratio": float(np.median(single)), "median_agent_steps": med(cost1)},
            "picked": {"queries": len(picked), "within_5pct": float(np.mean(picked <= 1.05)),
                       "median_ratio": float(np.median(picked)), "median_agent_steps": med(costk)},
            "queries_all_found": len(spread),   # the spread of ratios among seeds, over these queries:
            "median_seed_spread": float(np.median(spread)) if spread else None,
            "max_seed_spread": float(np.max(spread)) if spread else None}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("result")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    out = ensemble(json.loads(Path(a.result).read_text())["rows"])
    out["source"] = a.result
    print(json.dumps(out, indent=1))
    if a.out:
        from physarum_jax.io import write_json
        write_json(a.out, out)
    return out


if __name__ == "__main__":
    main()
