"""Flow-model queries (``plan --mode flow``): every (query, seed) of one map as one batch.

The batch advances ``every`` steps at a time; after each chunk every run still going is read
(readout.reading), its state saved (resumable), and a run that has converged leaves the batch.
A run converges at a snapshot whose reading is a single path of the same length as the last
snapshot's, or whose conductivities have stopped changing (every tube within STILL_TOL of the
largest D since the last snapshot) while a path is found.  Each run depends only on its
graph, parameters, query and seed, not on the batch it ran in.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from ..digest import array_sha256
from ..errors import InputError
from ..io import make_folder
from ..runs.checkpoint import check_plan, load_checkpoint, save_checkpoint
from ..runs.rollout import seed_keys
from ..stats.geodesic import Geodesic
from ..stats.metrics import ArenaOptimum, cropped_shortest
from .graph import build_graph
from .network import FlowModel, FlowStatic, flow_params_to_dict, make_flow_params
from .readout import reading

STILL_TOL = 1e-4   # ours: a network has stopped changing when no D moved more than this share of max D


@dataclasses.dataclass
class FlowResult:
    """What a flow batch leaves: the final state of each run (stacked) and its readings."""

    graph: object
    states: object                  # FlowState, leading axis: run
    readings: list                  # per run: list of (step, reading dict)
    timing: dict


def query_nodes(graph, arena):
    """(source, sink) nodes of an arena's query: the cells holding its two source points."""
    pts = np.floor(arena.source_points()).astype(int)
    nodes = [graph.node_at(x, y) for x, y in pts[:2]]
    if min(nodes) < 0:
        raise InputError(arena.path, "a query point lies off the free cells")
    return nodes


def converged_at(readings, still):
    """Whether the last reading ends the run: a single path read twice at one length, or a
    found path while nothing changes (``still``)."""
    if len(readings) < 2:
        return False
    (_, a), (_, b) = readings[-2], readings[-1]
    if not (a["path_found"] and b["path_found"]):
        return False
    same = math.isclose(a["path_length"], b["path_length"], rel_tol=1e-6)
    return bool(same and (b["single_path"] or still))


def run_flow(arenas, queries, seeds, max_steps, every, until_converged=True, params=None, progress=True,
             checkpoint_dir=None, static=None):
    """Run every (query, seed) with the flow model; returns (rows, FlowResult).  ``params``:
    FLOW_DEFAULTS overrides; ``static``: FlowStatic fields (rule, solver)."""
    free = arenas[0].free_space | (arenas[0].sources > 0)
    graph = build_graph(free)
    model = FlowModel(graph, FlowStatic(**(static or {})))
    p = make_flow_params(graph, params)
    geo = Geodesic(arenas[0].measured_space)
    optima = [ArenaOptimum(a, geo) for a in arenas]
    runs = [(k, s) for k in range(len(arenas)) for s in seeds]
    ends = [query_nodes(graph, arenas[k]) for k, _ in runs]
    init = jax.jit(jax.vmap(model.init, in_axes=(None, 0, 0, 0)))
    keys = jnp.stack([seed_keys(int(s))[0] for _, s in runs])
    states = init(p, jnp.asarray([e[0] for e in ends]), jnp.asarray([e[1] for e in ends]), keys)
    readings = [[] for _ in runs]
    store = _Store(checkpoint_dir, graph, runs, ends, p, model.static, max_steps, every)
    states, readings = store.resume(states, readings)
    n = len(runs)
    active = [b for b in range(n) if not _done(readings[b], until_converged, max_steps)]
    advance = model.advance(every)
    t0 = time.perf_counter()
    from tqdm import tqdm
    bar = tqdm(total=max_steps, desc="plan flow", disable=not progress, leave=False, unit="step")
    bar.update(min((len(r) * every for r in readings), default=0))
    previous = {b: np.asarray(states.conductivity[b]) for b in active}
    while active:
        idx = jnp.asarray(active)
        sub = jax.tree_util.tree_map(lambda x: x[idx], states)
        batch_p = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (len(active),) + x.shape), p)
        sub = advance(sub, batch_p)
        states = jax.tree_util.tree_map(lambda full, part: full.at[idx].set(part), states, sub)
        t = int(sub.t[0])
        for k, b in enumerate(active):
            d = np.asarray(sub.conductivity[k])
            r = reading(graph, graph.length, d, np.asarray(sub.flux[k]), *ends[b])
            r["still"] = bool(np.abs(d - previous[b]).max() <= STILL_TOL * d.max())
            previous[b] = d
            readings[b].append((t, r))
            r["converged"] = converged_at(readings[b], r["still"])
        store.save(states, readings)
        active = [b for b in active if not _done(readings[b], until_converged, max_steps)]
        bar.update(every)
    bar.close()
    res = FlowResult(graph, states, readings, {"run": round(time.perf_counter() - t0, 3)})
    rows = [_row(k, s, queries[k], arenas[k], optima[k], readings[b], graph, free)
            for b, (k, s) in enumerate(runs)]
    return rows, res


def _done(readings, until_converged, max_steps):
    if readings and readings[-1][0] >= max_steps:
        return True
    return bool(until_converged and readings and readings[-1][1].get("converged"))


def _row(k, seed, q, arena, opt, readings, graph, free):
    for i in range(len(readings)):   # mark convergence on the readings (idempotent)
        readings[i][1]["converged"] = converged_at(readings[:i + 1], readings[i][1]["still"])
    conv = next((i for i, (_, r) in enumerate(readings) if r["converged"]), None)
    found = [i for i, (_, r) in enumerate(readings) if r["path_found"]]
    ro = conv if conv is not None else (found[-1] if found else None)
    unit = arena.scale
    opt_len, opt_path = opt.pair(0, 1)
    octile = opt.octile(0, 1)
    row = {"query": k, "seed": int(seed), "start": list(q.start), "goal": list(q.goal), "bucket": q.bucket,
           "scale": unit, "octile_optimum": octile / unit, "optimal_length": opt_len / unit,
           "optimal_path": None if opt_path is None else (np.asarray(opt_path, float) / unit).tolist(),
           "converged_step": None if conv is None else readings[conv][0],
           "steps_run": readings[-1][0] if readings else 0, "capped_step": None,
           "readout_step": None if ro is None else readings[ro][0],
           "single_path_step": next((t for t, r in readings if r["single_path"]), None),
           "path_found": False, "path_length": None, "length_ratio": None, "octile_length": None,
           "octile_ratio": None, "path": None, "single_path": False, "n_loops": None, "n_branches": None,
           "peak_population": None, "support_edges": None if ro is None else readings[ro][1]["support"]}
    if ro is None:
        return row
    r = readings[ro][1]
    cells = graph.cells[r["nodes"]]
    band = np.zeros(graph.shape, bool)
    band[cells[:, 0], cells[:, 1]] = True
    band = ndimage.binary_dilation(band, np.ones((3, 3), bool)) & free
    length, poly = cropped_shortest(band, opt.points[0], opt.points[1])
    row.update(path_found=True, path_length=length / unit, length_ratio=length / opt_len if opt_len > 0 else None,
               octile_length=r["path_length"] / unit, octile_ratio=r["path_length"] / octile if octile > 0 else None,
               path=((cells[:, ::-1] + 0.5) / unit).tolist(),
               single_path=r["single_path"])
    return row


class _Store:
    """The checkpoint of a flow batch: ``plan.json`` (what runs) and ``state.npz`` (the states
    and every reading so far), rewritten after each chunk."""

    def __init__(self, directory, graph, runs, ends, params, static, max_steps, every):
        self.dir = None if directory is None else Path(directory)
        self.plan = {"model": "flow", "graph": array_sha256(graph.cells, graph.edges), "runs": [list(r) for r in runs],
                     "ends": [list(map(int, e)) for e in ends], "params": flow_params_to_dict(params),
                     "cost": array_sha256(np.asarray(params.cost)), "static": repr(static),
                     "max_steps": max_steps, "every": every}

    def resume(self, states, readings):
        if self.dir is None:
            return states, readings
        make_folder(self.dir)
        if check_plan(self.dir, self.plan):
            return states, readings
        ck = self.dir / "state.npz"
        if not ck.exists():
            return states, readings
        states, meta = load_checkpoint(ck, states)
        out = [[(t, dict(r, nodes=None if r["nodes"] is None else np.asarray(r["nodes"]))) for t, r in rs]
               for rs in meta["readings"]]
        return states, out

    def save(self, states, readings):
        if self.dir is None:
            return
        rs = [[(t, dict(r, nodes=None if r["nodes"] is None else np.asarray(r["nodes"]).tolist())) for t, r in rr]
              for rr in readings]
        save_checkpoint(self.dir / "state.npz", states, {"readings": rs})


def draw_flow(path, arenas, rows, result, max_panels=16):
    """plans.png for flow runs: for the first seed of each query, log10 of each cell's largest
    tube conductivity (dark: withered at the floor, bright: D near 1) over the map, the
    optimal path (blue) and the path read from the flux (red)."""
    from ..io import save_image
    from ..runs.viz import first_of_each_query, label, montage, with_paths

    g = result.graph
    on = g.to_grid(np.ones(g.n_nodes, bool), False)
    panels = []
    for b, r in first_of_each_query(rows, max_panels):
        a = arenas[r["query"]]
        d = g.edge_grid(np.asarray(result.states.conductivity[b]))
        logd = np.clip((np.log10(np.maximum(d, 1e-12)) + 12) / 12, 0, 1)   # 1e-12 .. 1 -> 0 .. 1
        rgb = np.zeros(a.shape + (3,), np.uint8)
        rgb[~on] = 90
        rgb[on] = (np.stack([logd * 230, logd * 190, 40 + logd * 40], -1)[on]).astype(np.uint8)
        read = (f"{r['octile_ratio']:.4f} {'single' if r['single_path'] else 'net'}" if r["path_found"]
                else "no path")
        panels.append(label(with_paths(rgb, r, a.scale), f"q{r['query']} t={r['steps_run']} {read}"))
    save_image(path, montage(panels, min(4, len(panels))))
