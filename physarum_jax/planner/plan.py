"""Path planning queries: ``physarum-jax plan``.

K queries (start, goal) on one map run as one compiled, vmapped batch: the map's geometry is
shared and each query's source discs are data of its run (``Params.source_labels``), so no
query recompiles.  A run stops at convergence (:class:`Convergence`) or at ``max_steps``.

Outputs in ``DIR``: ``plans.json`` (one object per (query, seed), read at the readout step),
``summary.json`` (overall and per scenario bucket) and ``plans.png`` (each blob path over the
map beside the optimal one).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..digest import array_sha256
from ..errors import InputError
from ..io import save_image
from ..model.params import Static, check_param_overrides, make_params
from ..model.step import Model
from ..runs.batch import run_batch
from ..runs.viz import first_of_each_query, label, montage, with_paths
from ..stats.geodesic import Geodesic
from ..stats.metrics import CONVERGED_TOL, ArenaOptimum, frame_summary, path_metrics
from ..stats.octile import octile_length
from .movingai import map_arena, parse_scale, parse_xy, read_map, read_scen

WINDOW = 5   # ours: snapshots a single path must hold, ratio within CONVERGED_TOL, to count as converged
# Ours: snapshots a network (loops or side branches) must hold unchanged, its ratio within
# CONVERGED_TOL, its loop and branch counts fixed and the area of its branches within
# NETWORK_AREA_TOL, before it counts as converged: at plan's --every 100, 2,000 steps, over
# which a dead end withdrawing at the model's 0.02 px/step (docs/design-notes.md) loses about
# 40 px of length, a band 8 px wide: more than 5 % of any branch under 6,400 px.
NETWORK_WINDOW = 20
NETWORK_AREA_TOL = 0.05


@dataclasses.dataclass(frozen=True)
class Query:
    start: tuple              # (x, y) cell
    goal: tuple
    bucket: int | None = None
    octile_optimum: float | None = None   # from the .scen file where there is one


# Named parameter sets for ``plan --preset``: "paper" is the appendix (params.PAPER_DEFAULTS)
# at lattice scale 1, in shrink mode; "planner" is what the planner's training sets chose
# (docs/planner.md, *Presets*): grow mode, walls joined to the lattice edge as field sinks that
# sensors do not see through (rays sampled every px at the paper's offset), and maps drawn at
# the automatic lattice scale, their wall islands exposure obstacles where that scale is coarser
# than the map (movingai.ISLANDS).  ``mode_params`` adds values for one mode only, so that
# ``--preset planner --mode shrink`` is the shrink planner as it was chosen.  ``reproduce``
# always uses the paper's values.
PRESETS = {
    "paper": {"mode": "shrink", "params": {}, "mode_params": {}, "static": {}, "scale": 1, "islands": "wall"},
    "planner": {"mode": "grow", "params": {"wall_absorption": 1.0}, "mode_params": {"grow": {"division_max": 20.0}},
                "static": {"occlusion_samples": 7, "occluders": "edge"}, "scale": "auto", "islands": "auto"},
}


def preset_params(preset, mode) -> dict:
    """The parameter overrides of ``preset`` (a PRESETS entry) in ``mode``."""
    return {**preset["params"], **preset["mode_params"].get(mode, {})}


PRESET_STATIC = ("occlusion_samples", "occluders")   # the Static options a preset sets


def preset_static(preset, **given) -> dict:
    """Every Static option of PRESET_STATIC for ``preset`` (a PRESETS entry): ``given`` where
    not None, else the preset's, else Static's default; what the model is built with and the
    manifest records."""
    defaults = {f.name: f.default for f in dataclasses.fields(Static)}
    return {k: given[k] if given.get(k) is not None else preset["static"].get(k, defaults[k]) for k in PRESET_STATIC}


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """A ``plan`` run's configuration, resolved once from a preset, a mode and overrides
    (:func:`resolve`): what the command line and the experiments build their runs from."""

    preset: str
    mode: str                # "grow" or "shrink"
    params: dict             # parameter overrides (preset, then mode, then the caller's)
    static: dict             # Static options (PRESET_STATIC)
    scale: object            # "auto", an int k, or a float 1/n
    islands: str             # "wall", "exposure" or "auto"


MODES = ("grow", "shrink", "flow")   # flow: Tero's tube network (physarum_jax.flow), not Jones's agents
FLOW_STATIC = ("rule", "solver")      # the flow model's static options (flow.network.FlowStatic)


def resolve(preset="planner", mode=None, scale=None, islands=None, params=None, rule=None, solver=None,
            **static) -> PlanConfig:
    """The :class:`PlanConfig` of ``preset`` (a PRESETS name) with each given value in place of
    the preset's: ``mode``, ``scale`` (text or number, movingai.parse_scale), ``islands``,
    ``params`` (overrides, checked) and Static options (``occlusion_samples``, ``occluders``).
    In ``flow`` mode the preset's agent parameters do not apply: ``params`` are the flow
    model's (flow.network.FLOW_DEFAULTS), ``rule`` and ``solver`` its static options, and the
    scale is 1 (the map's own cells) unless given."""
    if preset not in PRESETS:
        raise InputError("--preset", f"unknown preset {preset!r}; use one of {', '.join(PRESETS)}")
    p = PRESETS[preset]
    mode = mode or p["mode"]
    if mode not in MODES:
        raise InputError("--mode", f"unknown mode {mode!r}; use one of {', '.join(MODES)}")
    if mode == "flow":
        from ..flow.network import FlowStatic, check_flow_overrides
        check_flow_overrides("--param", dict(params or {}))
        flow_static = {"rule": rule or FlowStatic.rule, "solver": solver or FlowStatic.solver}
        return PlanConfig(preset, mode, dict(params or {}), flow_static,
                          parse_scale(str(scale if scale is not None else 1)), islands or "wall")
    if rule is not None or solver is not None:
        raise InputError("--rule" if rule is not None else "--solver", "is an option of --mode flow")
    params = {**preset_params(p, mode), **(params or {})}
    check_param_overrides("--param", params, where="")
    return PlanConfig(preset, mode, params, preset_static(p, **static),
                      parse_scale(str(scale if scale is not None else p["scale"])), islands or p["islands"])


class Convergence:
    """The stopping rule: a run has converged at snapshot k when its reading has stopped
    changing.  A single path (metrics.frame_summary) must be found at snapshots k - window + 1
    .. k with its octile ratio within CONVERGED_TOL of the ratio at k; a network (loops or
    side branches left) must hold over ``network_window`` snapshots with the same ratio, the
    same loop and branch counts and its area within NETWORK_AREA_TOL, so that no branch or loop
    is still withdrawing.  ``converged_step`` is the step of the first such k.  Readings are
    cached, so each snapshot is read once.  ``max_agents``: a run whose population passes it at
    a snapshot is stopped there (``capped``), since a blob that floods the map holds no path
    worth its cost; ``stop_converged``: whether a converged run may stop (``--until
    converged``) or runs on to its budget."""

    def __init__(self, opts, pairs, window=WINDOW, network_window=NETWORK_WINDOW, max_agents=None,
                 stop_converged=True):
        self.opts, self.pairs, self.window = opts, pairs, window
        self.network_window = max(window, network_window)
        self.max_agents, self.stop_converged = max_agents, stop_converged
        self.rows = [[] for _ in opts]
        self.converged = [None] * len(opts)    # snapshot index
        self.capped = [None] * len(opts)       # snapshot index where the population passed max_agents

    def settled(self, rows):
        """Whether the last snapshot of ``rows`` (a run's readings so far) ends a settled window."""
        last = rows[-1]
        if not last["path_found"]:
            return False
        n = self.window if last["single_path"] else self.network_window
        if len(rows) < n:
            return False
        w = rows[-n:]
        r = last["octile_ratio"]
        if not all(x["path_found"] and abs(x["octile_ratio"] - r) < CONVERGED_TOL * r for x in w):
            return False
        if last["single_path"]:
            return all(x["single_path"] for x in w)
        area = last["branch_area"]
        return all((x["n_loops"], x["n_branches"]) == (last["n_loops"], last["n_branches"]) and
                   abs(x["branch_area"] - area) <= NETWORK_AREA_TOL * area for x in w)

    def update(self, t, occ, first=0):
        """Read the snapshots (B, n, H, W) of runs ``first .. first + B - 1`` that follow those
        already read; True once each of those runs has been capped, or has converged where
        ``stop_converged``."""
        runs = range(first, first + occ.shape[0])
        for j, b in enumerate(runs):
            opt, rows = self.opts[b], self.rows[b]
            if self.capped[b] is not None:   # stopped: its readings end at the cap
                continue
            for f in range(occ.shape[1]):
                rows.append(frame_summary(occ[j, f], opt, self.pairs[b]))
                if self.converged[b] is None and self.settled(rows):
                    self.converged[b] = len(rows) - 1
                if self.max_agents is not None and rows[-1]["population"] > self.max_agents:
                    self.capped[b] = len(rows) - 1
                    break
        return all(self.capped[b] is not None or (self.stop_converged and self.converged[b] is not None)
                   for b in runs)


def sample_scenarios(scen, k=0, seed=0, min_length=0.0):
    """Queries from the Moving AI scenario file ``scen``: its rows with an optimum of at least
    ``min_length`` cells, and of those ``k`` drawn by numpy's ``default_rng(seed)`` without
    replacement (all where ``k`` is 0 or not less than their number), in file order."""
    rows = [r for r in read_scen(scen) if r.optimal >= min_length]
    if not rows:
        raise InputError(scen, f"no scenario with optimal length >= {min_length}")
    if k and k < len(rows):
        pick = np.random.default_rng(seed).choice(len(rows), k, replace=False)
        rows = [rows[i] for i in sorted(pick)]
    return [Query(r.start, r.goal, r.bucket, r.optimal) for r in rows]


def read_queries(args):
    """The queries of a ``plan`` command line (a .map's --start/--goal or --scen rows)."""
    if args.scen:
        return sample_scenarios(args.scen, args.sample, args.sample_seed, args.min_length)
    if args.start or args.goal:
        if not (args.start and args.goal):
            raise InputError("--start/--goal", "give both --start X,Y and --goal X,Y")
        s, g = (tuple(int(v) for v in parse_xy(p, f)) for p, f in ((args.start, "--start"), (args.goal, "--goal")))
        return [Query(s, g)]
    raise InputError(args.arena, "a .map needs --start X,Y --goal X,Y or --scen FILE")


def query_arenas(path, queries, source_radius, free=None, **kw):
    """One arena per query (the same map, its own source discs; ``free``: the map's free
    cells if already read); a query that cannot be connected is refused, with its optimum as
    infinite."""
    free = read_map(path) if free is None else free
    out = []
    for q in queries:
        a = map_arena(path, q.start, q.goal, source_radius, free=free, **kw)
        if not math.isfinite(octile_length(free, q.start, q.goal)):
            raise InputError(path, f"start {q.start} and goal {q.goal} are not connected (optimum infinite)")
        out.append(a)
    return out


def grow_arenas(arenas):
    """The queries' arenas in grow mode (chemotaxis.py): the goal (source 2) emits the
    long-range chemo-attractant, and the initial blob fills the start's disc (source 1).  The
    population is the largest start disc's px count, so every query's disc is filled and the
    queries share one program."""
    n = max(int(((a.sources == 1) & a.passable).sum()) for a in arenas)
    return [dataclasses.replace(a, emitter=2, population=n) for a in arenas]


def run_plans(arenas, queries, seeds, max_steps, every, until_converged=True, params=None, progress=True,
              checkpoint_dir=None, chunk_steps=None, window=WINDOW, static=None, max_agents=None):
    """Run every (query, seed) as one batch; returns (rows, result, convergence).
    ``static``: :class:`Static` fields for the model (``occlusion_samples``, ...);
    ``max_agents``: stop a run whose population passes it (:class:`Convergence`)."""
    model = Model.build(arenas[0], **(static or {}))
    plist, run_seeds, opts, pairs, qi = [], [], [], [], []
    optima, shared = [], {}
    for a in arenas:   # the queries of one map share its free space, so one visibility graph
        key = array_sha256(a.measured_space)
        if key not in shared:
            shared[key] = Geodesic(a.measured_space)
        optima.append(ArenaOptimum(a, shared[key]))
    for k, a in enumerate(arenas):
        p = make_params(a, params, "--param")
        for s in seeds:
            plist.append(p)
            run_seeds.append(s)
            opts.append(optima[k])
            pairs.append((0, 1))
            qi.append(k)
    conv = Convergence(opts, pairs, window, max_agents=max_agents, stop_converged=until_converged)
    hook = conv.update if until_converged or max_agents is not None else None
    res = run_batch(model, plist, run_seeds, max_steps, every, chunk_steps=chunk_steps or max(every, 500),
                    progress=progress, checkpoint_dir=checkpoint_dir, desc="plan", until=hook)
    if hook is None:
        conv.update(res.t, res.occ)
    rows = []
    for b, (s, k) in enumerate(zip(run_seeds, qi)):
        q, opt = queries[k], opts[b]
        c = conv.converged[b]
        found = [r["path_found"] for r in conv.rows[b]]
        ro = c if c is not None else (max(i for i, f in enumerate(found) if f) if any(found) else None)
        unit = arenas[k].scale   # lengths and points in map cells, the lattice's px / scale
        opt_len, opt_path = opt.pair(0, 1)
        row = {"query": k, "seed": int(s), "start": list(q.start), "goal": list(q.goal), "bucket": q.bucket,
               "scale": unit, "octile_optimum": opt.octile(0, 1) / unit, "optimal_length": opt_len / unit,
               "optimal_path": None if opt_path is None else (np.asarray(opt_path, float) / unit).tolist(),
               "converged_step": None if c is None else int(res.t[c]), "steps_run": res.steps_run(b),
               # The step at which the population passed max_agents and the run was stopped.
               "capped_step": None if conv.capped[b] is None else int(res.t[conv.capped[b]]),
               "readout_step": None if ro is None else int(res.t[ro]),
               # The first snapshot whose blob is a single path: pruned of loops and dead ends.
               "single_path_step": next((int(res.t[i]) for i, r in enumerate(conv.rows[b]) if r["single_path"]), None),
               "path_found": False, "path_length": None, "length_ratio": None, "path": None,
               # What the readout's blob is: a single path, or a network with loops and side
               # branches (metrics.frame_summary); and the most agents the run held.
               "single_path": bool(ro is not None and conv.rows[b][ro]["single_path"]),
               "n_loops": None if ro is None else conv.rows[b][ro]["n_loops"],
               "n_branches": None if ro is None else conv.rows[b][ro]["n_branches"],
               "peak_population": int(res.population[b, :len(conv.rows[b])].max()),
               # The blob's reading (metrics.frame_summary) at the readout, and at the last
               # snapshot: whether a found path is a single path or a network, and its spread.
               "reading": None if ro is None else _reading(conv.rows[b][ro]),
               "final_reading": _reading(conv.rows[b][-1])}
        if ro is not None:
            m = path_metrics(res.occ[b, ro], opt, with_path=True)
            row.update(path_found=bool(m["path_found"]),
                       path_length=None if m["path_length"] is None else m["path_length"] / unit,
                       length_ratio=m["length_ratio"],
                       path=None if m["path"] is None else (np.asarray(m["path"], float) / unit).tolist())
        rows.append(row)
    return rows, res, conv


READING = ("path_found", "octile_ratio", "connected", "width", "spread", "cover", "n_loops", "n_branches",
           "branch_area", "single_path", "population")


def _reading(summary):
    return {k: summary[k] for k in READING}


def octile_ratio(row):
    """A row's octile ratio: the flow model's path, or the blob's octile path at the readout."""
    if row.get("octile_ratio") is not None:
        return row["octile_ratio"]
    r = row.get("reading")
    v = None if r is None else r.get("octile_ratio")
    return None if v is None or not math.isfinite(v) else v


def summarise(rows):
    def block(rs):
        ratios = [r["length_ratio"] for r in rs if r["path_found"] and r["length_ratio"] is not None]
        peaks = [r["peak_population"] for r in rs if r["peak_population"] is not None]   # none in flow mode
        octile = [octile_ratio(r) for r in rs if r["path_found"] and octile_ratio(r) is not None]
        conv = [r["converged_step"] for r in rs if r["converged_step"] is not None]
        found = [r for r in rs if r["path_found"]]
        return {"runs": len(rs), "path_found_fraction": float(np.mean([r["path_found"] for r in rs])),
                "within_5pct_fraction": float(np.mean([bool(r["path_found"] and r["length_ratio"] is not None and
                                                            r["length_ratio"] <= 1.05) for r in rs])),
                # Of the runs that found a path, those whose readout is a single path.
                "single_path_of_found": float(np.mean([r["single_path"] for r in found])) if found else None,
                "median_peak_population": float(np.median(peaks)) if peaks else None,
                "median_length_ratio": float(np.median(ratios)) if ratios else None,
                "median_octile_ratio": float(np.median(octile)) if octile else None,
                "converged_fraction": float(np.mean([r["converged_step"] is not None for r in rs])),
                "capped_fraction": float(np.mean([r["capped_step"] is not None for r in rs])),
                "median_converged_step": float(np.median(conv)) if conv else None}
    out = block(rows)
    buckets = sorted({r["bucket"] for r in rows if r["bucket"] is not None})
    if buckets:
        out["buckets"] = {str(bk): block([r for r in rows if r["bucket"] == bk]) for bk in buckets}
    return out


def pick_shortest(rows):
    """Per query, the shortest blob path among its seeds (``plan --pick shortest``): one object
    per query with the seeds run, how many found a path, and the picked seed's row fields
    (None where no seed found one).  A seed ensemble is one batch, so K seeds cost one run's
    compile and K runs' steps."""
    out = []
    for k in sorted({r["query"] for r in rows}):
        rs = [r for r in rows if r["query"] == k]
        found = [r for r in rs if r["path_found"] and r["path_length"] is not None]
        best = min(found, key=lambda r: (r["path_length"], r["seed"])) if found else None
        out.append({"query": k, "start": rs[0]["start"], "goal": rs[0]["goal"], "bucket": rs[0]["bucket"],
                    "seeds": [r["seed"] for r in rs], "seeds_with_path": len(found),
                    "seed": None if best is None else best["seed"], "path_found": best is not None,
                    "path_length": None if best is None else best["path_length"],
                    "length_ratio": None if best is None else best["length_ratio"],
                    "optimal_length": rs[0]["optimal_length"]})
    return out


def summarise_picks(picks):
    ratios = [p["length_ratio"] for p in picks if p["path_found"] and p["length_ratio"] is not None]
    return {"queries": len(picks), "path_found_fraction": float(np.mean([p["path_found"] for p in picks])),
            "median_length_ratio": float(np.median(ratios)) if ratios else None}


def draw_plans(path, arenas, rows, result, max_panels=16):
    """plans.png: for the first seed of each query, the map with the blob (yellow) at the
    readout, or at the run's last snapshot where no path was found, the optimal path (blue)
    and the blob's path (red); each panel's title says which snapshot it shows, how many
    agents it holds, and whether the reading is a single path or a network."""
    panels = []
    for b, r in first_of_each_query(rows, max_panels):
        a = arenas[r["query"]]
        g = np.where(a.free_space, 0, 90).astype(np.uint8)
        rgb = np.stack([g, g, g], -1)
        shown = r["readout_step"] if r["readout_step"] is not None else r["steps_run"]
        occ = result.occ[b, int(np.flatnonzero(result.t == shown)[0])]
        rgb[occ] = (150, 120, 20)
        rgb[a.sources > 0] = 255
        im = with_paths(rgb, r, a.scale)
        if r["path_found"]:
            kind = "single" if r["single_path"] else f"net {r['n_loops']}L {r['n_branches']}B"
            read = f"{r['length_ratio']:.3f} {kind}"
        else:
            read = "no path"
        panels.append(label(im, f"q{r['query']} t={shown} n={int(occ.sum())} {read}"))
    save_image(path, montage(panels, min(4, len(panels))))
