"""The sequential model: agents updated one at a time in random order, as in Jones's original
implementation.  It measures how far the parallel claim drifts from sequential semantics
(docs/model.md, *Where we chose, and why*) and runs as ``physarum-jax run --engine sequential``.

It shares only the arena geometry with the JAX model.  Stimuli, diffusion and the rule
details (sensor clamping, own-cell moves, window counts including the agent) are written
again here, so the two implementations check each other.

The agent stages (motor, sensory, division, removal) are plain Python loops over agents in
sequential_kernels.py, compiled by numba where it is installed; ``compiled=False`` runs them
interpreted (the NumPy reference), and the two agree bit for bit (tests/test_reference).
Every random number is drawn per stage in NumPy, before the loop, so both consume one stream.
The sensory stage reads a trail that nothing changes during it, so its order does not matter.
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import math
import multiprocessing

import jax
import numpy as np
from scipy import ndimage
from tqdm import tqdm

from ..model.params import PAPER_DEFAULTS, make_params
from ..model.state import Agents, State, border_walls, wall_sites
from .batch import BatchResult
from .sequential_kernels import KERNELS_COMPILED, KERNELS_PYTHON, NEIGHBOURS, has_compiler


def _scheduled(base, events, key, s):
    """The factor in force at step ``s``: ``base`` until the first event that sets ``key``."""
    val = base
    for ev in sorted(events, key=lambda e: e["step"]):
        if key in ev and ev["step"] <= s:
            val = ev[key]
    return val


class SequentialModel:
    """One sequential run.  ``params``: overrides of the paper defaults (after the sidecar's);
    the sidecar's events are followed (sources removed, repellent factors).

    Two switches take one parallel mechanism into the sequential update, to measure the drift
    it causes (docs/fidelity.md): ``vacated="closed"``: a cell occupied at the start of the
    step stays closed to others during it; ``adapt="parallel"``: division and removal count
    windows on the occupancy from before their stage, as the parallel model once did
    (``"parallel-division"``, ``"parallel-removal"``: one of them)."""

    def __init__(self, arena, seed, params: dict | None = None, wall_depth=1, compiled=None,
                 adapt_window=9, exposure_window=11, diffusion_window=3, edge="wall",
                 vacated="open", adapt="sequential"):
        self.p = {k: v[0] for k, v in PAPER_DEFAULTS.items()}
        self.p.update(arena.params)
        self.p.update(params or {})
        compiled = has_compiler() if compiled is None else compiled
        if compiled and not has_compiler():
            raise RuntimeError("the compiled sequential engine needs numba: pip install -e '.[reference]'")
        self.k = KERNELS_COMPILED if compiled else KERNELS_PYTHON
        self.r_adapt, self.k_exp, self.k_diff = adapt_window // 2, exposure_window, diffusion_window
        self.edge = edge
        if vacated not in ("open", "closed") or adapt not in ("sequential", "parallel", "parallel-division",
                                                              "parallel-removal"):
            raise ValueError(f"vacated must be open/closed and adapt sequential/parallel, got {vacated!r}, {adapt!r}")
        self.vacated, self.adapt = vacated, adapt
        self.events = list(arena.events)
        self.rng = np.random.default_rng(seed)
        self.h, self.w = arena.shape
        wall = arena.wall
        self.passable = np.ascontiguousarray(~wall)
        self.wall_edge = wall_sites(wall, wall_depth)
        self.absorbing = border_walls(wall)
        self.obstacle = arena.obstacle
        self.source_labels = np.asarray(arena.sources)
        self.off_step = np.full(arena.n_sources + 1, np.iinfo(np.int64).max)
        for ev in self.events:
            for k in ev.get("remove_sources", []):
                self.off_step[k] = min(self.off_step[k], ev["step"])
        cells = np.flatnonzero(arena.coverable)
        pick = self.rng.choice(cells, arena.population, replace=False)
        self.pos = np.stack([pick % self.w, pick // self.w], 1) + self.rng.uniform(0, 0.999, (len(pick), 2))
        self.heading = self.rng.uniform(0, 2 * np.pi, len(pick))
        self.moved = np.zeros(len(pick), bool)
        self.occ = np.zeros((self.h, self.w), bool)
        self.occ.flat[pick] = True
        self._open = np.zeros_like(self.occ)
        self.trail = np.zeros((self.h, self.w))
        self.t = 0
        self.moves_tried = 0
        self.moves_made = 0

    def _count(self, k):
        return ndimage.uniform_filter(self.occ.astype(float), k, mode="constant") * k * k

    def _project(self, s):
        p = self.p
        active = s < self.off_step
        active[0] = False
        self.trail[active[self.source_labels]] += p["source_strength"]
        wall_f = _scheduled(p["wall_factor"], self.events, "wall_repellent", s)
        self.trail[self.wall_edge] += p["wall_strength"] * wall_f
        if self.obstacle.any():
            obst_f = _scheduled(p["obstacle_factor"], self.events, "obstacle_repellent", s)
            cnt = np.rint(self._count(self.k_exp))
            exposed = self.obstacle & (cnt <= p["exposure_threshold"])
            self.trail[self.obstacle] += (
                np.where(exposed, p["obstacle_exposed"], p["obstacle_covered"])[self.obstacle] * obst_f
            )

    def _sense(self):
        """Sensory stage (order-free: the trail does not change during it)."""
        p = self.p
        n = len(self.pos)
        u = self.rng.random((2, n))
        sa = np.deg2rad(p["sensor_angle"])
        self.k["sense"](self.pos, np.cos(self.heading), np.sin(self.heading), math.cos(sa), math.sin(sa),
                        float(p["sensor_offset"]), float(np.deg2rad(p["rotation_angle"])), float(p["random_side"]),
                        self.trail, self.edge == "mirror", u, self.heading)

    def step(self):
        p = self.p
        s = self.t + 1
        n = len(self.pos)
        self._project(s)
        order = self.rng.permutation(n)
        u_head = self.rng.random(n)
        step = p["step_size"]
        self.moves_tried += n
        closed = self.occ.copy() if self.vacated == "closed" else self._open
        self.moves_made += self.k["motor"](order, self.pos, step * np.cos(self.heading), step * np.sin(self.heading),
                                           u_head, self.heading, self.occ, closed, self.passable, self.trail,
                                           float(p["deposit"]), self.moved)
        self._sense()
        k = self.k_diff
        pad = np.pad(self.trail, k // 2, mode="symmetric" if self.edge == "mirror" else "constant")
        self.trail = ndimage.uniform_filter(pad, k, mode="constant")[k // 2:-(k // 2), k // 2:-(k // 2)] * p["damping"]
        self.trail[self.absorbing] *= 1.0 - p["wall_absorption"]
        if s % p["division_interval"] == 0:
            self._divide()
        if s % p["removal_interval"] == 0:
            self._remove()
        self.t = s

    def _counted(self, stage):
        """The occupancy that division or removal (``stage``) counts windows on."""
        return self.occ.copy() if self.adapt in ("parallel", f"parallel-{stage}") else self.occ

    def _divide(self):
        p = self.p
        n = len(self.pos)
        order = self.rng.permutation(n)
        u = self.rng.random((4, n))
        cpos, chead = np.empty((n, 2)), np.empty(n)
        m = self.k["divide"](
            order,
            self.pos,
            self.moved,
            self.occ,
            self._counted("division"),
            self.passable,
            float(p["division_min"]),
            float(p["division_max"]),
            self.r_adapt,
            NEIGHBOURS,
            u,
            cpos,
            chead,
        )
        if m:
            self.pos = np.concatenate([self.pos, cpos[:m]])
            self.heading = np.concatenate([self.heading, chead[:m]])
            self.moved = np.concatenate([self.moved, np.zeros(m, bool)])

    def _remove(self):
        p = self.p
        n = len(self.pos)
        order = self.rng.permutation(n)
        keep = np.ones(n, bool)
        self.k["remove"](
            order,
            self.pos,
            self.occ,
            self._counted("removal"),
            float(p["removal_min"]),
            float(p["removal_max"]),
            self.r_adapt,
            keep,
        )
        self.pos, self.heading, self.moved = self.pos[keep], self.heading[keep], self.moved[keep]

    @property
    def population(self):
        return len(self.pos)


def _run_one(arena, seed, steps, every, params, frames, model_kw):
    """One sequential run: (population, moved fraction and frames per snapshot, final model)."""
    m = SequentialModel(arena, int(seed), params, **model_kw)
    pop, mv, oc = [m.population], [0.0], [m.occ.copy()] if frames else []
    for t in range(1, steps + 1):
        m.step()
        if t % every == 0:
            pop.append(m.population)
            mv.append(m.moved.sum() / max(m.population, 1))   # as the parallel snapshots: movers alive now
            if frames:
                oc.append(m.occ.copy())
    m.k = m.rng = None   # kernels and generator stay behind (not picklable / not needed)
    return pop, mv, oc, m


def run_sequential(arena, seeds, steps, every, params: dict | None = None, *, progress=False, frames=True,
                   workers=1, desc="sequential", **model_kw):
    """``len(seeds)`` sequential runs as a :class:`BatchResult` shaped like
    :func:`batch.run_batch`'s (snapshots every ``every`` steps, t=0 included), so that reports
    and metrics read both engines alike.  Runs go ``workers`` at a time in separate processes.
    ``model_kw``: :class:`SequentialModel` options."""
    if steps % every:
        raise ValueError(f"steps ({steps}) must be a multiple of the snapshot interval ({every})")
    jobs = [(arena, s, steps, every, params, frames, model_kw) for s in seeds]
    bar = None
    if progress:
        bar = tqdm(total=len(seeds), desc=desc, unit="run")
    if workers > 1 and len(seeds) > 1:
        ctx = multiprocessing.get_context("spawn")   # JAX's threads do not survive fork
        with ProcessPoolExecutor(min(workers, len(seeds)), mp_context=ctx) as ex:
            futs = [ex.submit(_run_one, *j) for j in jobs]
            outs = []
            for f in futs:
                outs.append(f.result())
                if bar is not None:
                    bar.update(1)
    else:
        outs = []
        for j in jobs:
            outs.append(_run_one(*j))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    pops, moved, occs, models = zip(*outs)
    cap = max(m.population for m in models)
    b = len(models)
    pos, head, alive = np.zeros((b, 2, cap), np.float32), np.zeros((b, 2, cap), np.float32), np.zeros((b, cap), bool)
    for k, m in enumerate(models):
        n = m.population
        pos[k, :, :n] = m.pos.T
        head[k, :, :n] = np.cos(m.heading), np.sin(m.heading)
        alive[k, :n] = True
    pb = _stack(make_params(arena, params), b)
    agents = Agents(pos=pos, heading=head, ids=np.broadcast_to(np.arange(cap, dtype=np.uint32), (b, cap)).copy(),
                    alive=alive, moved=np.zeros((b, cap), bool))
    state = State(
        agents=agents,
        occ=np.stack([m.occ for m in models]),
        trail=np.stack([m.trail.astype(np.float32) for m in models]),
        t=np.int32(steps),
        overflow=np.zeros(b, np.int32),
        next_id=np.array([m.population for m in models], np.uint32),
        params=pb,
    )
    t = np.arange(0, steps + 1, every)
    occ = np.array(occs, bool) if frames else np.zeros((b, 0, 0, 0), bool)
    return BatchResult([int(s) for s in seeds], state, t, np.array(pops, np.int32), np.array(moved, np.float32), occ,
                       np.zeros((b, 0, 0, 0), np.float32), _axes(state))


def _stack(params, b):
    """``params`` with every leaf given a leading batch axis of size ``b`` (numpy)."""
    return jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (b,) + np.shape(x)).copy(), params)


def _axes(state):
    axes = jax.tree_util.tree_map(lambda _: 0, state)
    return axes.replace(t=None)
