"""Batches: many (seed, parameter set) runs as one compiled program (programs.py), in chunks.

Only the parameter fields that differ across the batch get a batch axis; the step counter
``t`` never does, so the population tests stay real ``lax.cond``s under vmap.  With more
than one device the batch axis is sharded over a 1-D mesh (``jax.sharding``); for several
hosts call ``jax.distributed.initialize()`` first and every process sees the global mesh.
On several CPU devices a batch larger than the device count runs as consecutive groups of
one run per device (:func:`group_size_for`).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..model.params import Params
from ..model.state import State
from .capacity import COMPACT_STEPS, bucket_above, bucket_below, buckets, capacity_for, repack, with_slots
from .checkpoint import ChunkStore
from .compile_cache import ensure_cache
from .programs import Batch
from .rollout import Snapshots
from .sharding import stack_params


@dataclasses.dataclass
class BatchResult:
    """Host-side (numpy) outcome of :func:`run_batch`; batch axis first everywhere but ``t``."""

    seeds: list
    state: State                 # final states, batched leaves (B, ...)
    t: np.ndarray                # (n,) snapshot steps, t=0 included
    population: np.ndarray       # (B, n) int32
    moved: np.ndarray            # (B, n) float32 fraction of agents that moved at that step (0 at t=0)
    occ: np.ndarray              # (B, n, H, W) bool (empty when frames are off)
    trail: np.ndarray            # (B, n, H, W) float32 (empty unless field frames are on)
    state_axes: State = None     # which state leaves carry the batch axis (0) and which not (None)
    timing: dict = dataclasses.field(default_factory=dict)   # compile_s, run_s (wall seconds)
    # (B,) int: the last step each run was simulated to (a group that ``until`` stopped early
    # ends before ``t[-1]``; its snapshots after that repeat its last one); None: ``t[-1]``.
    run_steps: np.ndarray = None

    def steps_run(self, b):
        """The last step run ``b`` was simulated to."""
        return int(self.t[-1] if self.run_steps is None else self.run_steps[b])


def divisor_at_most(n, k):
    """The largest divisor of ``n`` that is at most ``k``."""
    return max(d for d in range(1, min(n, k) + 1) if n % d == 0)


def group_size_for(n_runs, n_devices, platform):
    """Runs per compiled batch.  On several CPU devices, one run per device: a group of as many
    runs as devices, groups in sequence (docs/performance.md, *Where the time goes*: with more devices than cores,
    several runs per device ran 2.5x slower than one).  Elsewhere, the whole batch at once."""
    if platform == "cpu" and 1 < n_devices < n_runs:
        return n_devices
    return n_runs


def run_batch(model, params, seeds, steps, every, *, chunk_steps=1000, frames=True, field_frames=False,
              progress=False, checkpoint_dir=None, n_devices=None, desc="simulate", group_size=None,
              until=None, compaction=True, inspect=None) -> BatchResult:
    """Run ``len(seeds)`` simulations as vmapped (and, on several devices, sharded) batches.

    ``params``: one Params for all, or a list (one per seed).  ``steps`` must be a multiple of
    ``every``.  Work is done in chunks of about ``chunk_steps``; with ``checkpoint_dir`` each
    finished chunk is saved and a rerun with the same arguments resumes after the last one.
    Runs are made ``group_size`` at a time (default :func:`group_size_for`); results do not
    depend on it.  ``until(t, occ, first) -> bool``, called before each chunk with the snapshot
    steps (n,) and the frames (B, n, H, W) that it has not seen yet of the group's runs
    ``first .. first + B - 1`` (and once at the end), stops a group
    early when it returns True (the result then ends at that chunk; a resumed run stops at the
    same chunk).  ``inspect(state, first)``, if given, sees the (device, possibly padded and
    compacted) batch State after each chunk; it must not change it.  ``compaction``: re-pack
    into capacity buckets between segments (see :func:`_run_group`); results do not depend on
    it.  ``BatchResult.timing`` has the seconds spent compiling and running.
    """
    ensure_cache()

    seeds = [int(s) for s in seeds]
    if steps % every:
        raise InputError("--steps", f"steps ({steps}) must be a multiple of the snapshot interval ({every})")
    plist = list(params) if isinstance(params, (list, tuple)) else [params] * len(seeds)
    if len(plist) != len(seeds):
        raise ValueError("one parameter set per seed")
    ndev = n_devices or len(jax.devices())
    size = group_size or group_size_for(len(seeds), ndev, jax.devices()[0].platform)
    plan = RunPlan(steps, every, chunk_steps, frames, field_frames, compaction)
    hooks = Hooks(progress, until, inspect)
    timing, runners = {}, {}
    if size >= len(seeds):
        return _run_group(model, plist, seeds, plan, hooks, ndev=ndev, runners=runners, timing=timing,
                          checkpoint_dir=checkpoint_dir, desc=desc)
    parts = []
    starts = range(0, len(seeds), size)
    for k, lo in enumerate(starts):
        ck = None if checkpoint_dir is None else Path(checkpoint_dir) / f"group_{k:04d}"
        parts.append(_run_group(model, plist[lo:lo + size], seeds[lo:lo + size], plan, hooks, ndev=ndev,
                                runners=runners, timing=timing, checkpoint_dir=ck,
                                desc=f"{desc} {k + 1}/{len(starts)}", first=lo))
    out = _concat(parts)
    out.timing = dict(timing)
    return out


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """What each group of a :func:`run_batch` call runs and records."""

    steps: int
    every: int               # snapshot interval (steps)
    chunk_steps: int = 1000  # about this many steps per chunk (progress, checkpoints, the until hook)
    frames: bool = True
    field_frames: bool = False
    compaction: bool = True

    @property
    def n_snapshots(self):
        return self.steps // self.every

    @property
    def chunk_snapshots(self):
        return divisor_at_most(self.n_snapshots, max(1, self.chunk_steps // self.every))

    @property
    def segment_snapshots(self):
        """Snapshots per segment: with compaction a chunk runs in segments of about
        COMPACT_STEPS, the bucket chosen anew before each (the blob shrinks fastest early,
        when a chunk would hold its first bucket too long)."""
        if not self.compaction:
            return self.chunk_snapshots
        return divisor_at_most(self.chunk_snapshots, max(1, COMPACT_STEPS // self.every))


@dataclasses.dataclass(frozen=True)
class Hooks:
    """The caller's view of a run: a progress bar, an early stop and a state inspector
    (see :func:`run_batch`)."""

    progress: bool = False
    until: object = None
    inspect: object = None


def _run_group(model, plist, seeds, plan: RunPlan, hooks: Hooks, *, ndev, runners, timing, checkpoint_dir=None,
               desc="simulate", first=0) -> BatchResult:
    """One compiled batch of runs (``runners`` caches compiled programs across groups): prepare,
    drive, collect.

    With compaction the batch is re-packed before each segment into the capacity bucket of its
    largest live population (:func:`capacity_for`), each bucket's program compiled once.  A
    segment that loses children for want of a slot at a reduced capacity is run again from its
    start at a larger bucket, so overflow happens only where it would at full capacity
    and the results equal those without compaction."""
    g = _Group.prepare(model, plist, seeds, plan, ndev, runners, timing, checkpoint_dir)
    g.drive(hooks, desc, first)
    return g.collect()


@dataclasses.dataclass
class _Group:
    """A group's padded batch, its programs and its progress (state, snapshots, chunks done)."""

    model: object
    plan: RunPlan
    seeds: list               # the group's own seeds (unpadded)
    padded: list              # seeds padded to a multiple of the device count
    axes: Params
    ndev: int
    runners: dict
    timing: dict
    store: object             # ChunkStore or None
    state: State = None
    snaps: list = None
    done: int = 0
    run_keys: object = None

    @classmethod
    def prepare(cls, model, plist, seeds, plan, ndev, runners, timing, checkpoint_dir):
        ndev = min(ndev, len(seeds))   # a batch smaller than the mesh: one run per device, no padding
        pad = (-len(seeds)) % ndev
        padded, pplist = seeds + seeds[-1:] * pad, list(plist) + list(plist[-1:]) * pad
        pbatch, axes = stack_params(pplist)
        batched = [f for f in ("division_interval", "removal_interval") if getattr(axes, f) == 0]
        if batched:   # the step tests them with lax.cond, which vmap turns into running both branches
            warnings.warn(f"{', '.join(batched)} differ across the batch: every run then pays for division and "
                          "removal on every step; batch runs with equal intervals together for speed", stacklevel=4)
        store = (ChunkStore(checkpoint_dir, model, padded, pplist, plan.steps, plan.every, plan.chunk_snapshots)
                 if checkpoint_dir else None)
        g = cls(model, plan, seeds, padded, axes, ndev, runners, timing, store)
        runner = g.runner(model.static.capacity)
        init_keys, run_keys = runner.keys(padded)
        if store is not None:
            g.state, g.done, g.snaps = store.resume(lambda cap: with_slots(runner.run_init(init_keys, pbatch), cap))
        if g.state is None:
            g.state = runner.run_init(init_keys, pbatch)
            g.snaps, g.done = [_host_snap(g.state, plan.frames, plan.field_frames)], 0
            if store is not None:
                store.save_initial(g.snaps[0])
        if jax.process_count() == 1:   # with several processes states stay on the host (to_host)
            g.state = runner.place(g.state, runner.state_axes)
        g.run_keys = runner.place(run_keys, 0)
        return g

    def runner(self, cap) -> Batch:
        """The compiled program for ``cap`` agent slots (one per bucket, shared across groups)."""
        p = self.plan
        key = (repr(self.axes), len(self.padded), self.ndev, p.segment_snapshots, cap)
        if key not in self.runners:
            self.runners[key] = Batch(self.model.with_capacity(cap), self.axes, p.every, p.segment_snapshots,
                                      p.frames, p.field_frames, self.timing, self.ndev)
        return self.runners[key]

    def drive(self, hooks, desc, first):
        """Run the chunks not done yet, saving each; ``hooks.until`` may stop early."""
        p = self.plan
        n_chunks = p.n_snapshots // p.chunk_snapshots
        bar = _progress(hooks.progress, n_chunks, self.done, desc)
        fed = 0

        def stop():
            nonlocal fed
            if hooks.until is None:
                return False
            new, fed = self.snaps[fed:], len(self.snaps)
            t = np.concatenate([np.atleast_1d(s.t) for s in new])
            occ = np.concatenate([_bt(s.occ, len(self.padded)) for s in new], 1)[:len(self.seeds)]
            return bool(hooks.until(t, occ, first))

        for i in range(self.done, n_chunks):
            if stop():
                break
            parts = []
            for _ in range(p.chunk_snapshots // p.segment_snapshots):
                sn, cap = self._segment()
                parts.append(sn)
            sn = jax.tree_util.tree_map(lambda *x: np.concatenate([np.asarray(v) for v in x]), *parts)
            if not bool(jnp.all(jnp.isfinite(self.state.trail))):   # never yield metrics of a broken field
                raise InputError("parameters", f"the field became non-finite by step {int(self.state.t)}; a "
                                 "parameter or event factor is too large for float32")
            self.snaps.append(sn)
            if hooks.inspect is not None:
                hooks.inspect(self.state, first)
            if self.store is not None:
                self.store.save(i, self.state, sn)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(t=int(self.state.t), alive=int(np.asarray(self.state.population).mean()), slots=cap)
        if bar is not None:
            bar.close()
        if fed < len(self.snaps):
            stop()   # the hook sees every snapshot

    def _segment(self):
        """Advance one segment in the capacity bucket of the live population (compaction) or at
        the state's own; a segment that loses children at a reduced capacity runs again from
        its start at a larger bucket.  Returns (snapshots, capacity)."""
        full = self.model.static.capacity
        cap = np.shape(self.state.agents.alive)[-1]
        if self.plan.compaction:
            cap = capacity_for(int(np.asarray(self.state.agents.alive).sum(-1).max()), full)
        start = self._placed(self.state, cap)
        if self.plan.compaction and cap > buckets(full)[-1]:
            self._prefetch(start, bucket_below(cap, full))
        while True:
            state, sn = self.runner(cap).run(start, self.run_keys)
            if cap >= full or int(np.max(np.asarray(state.overflow) - np.asarray(start.overflow))) == 0:
                self.state = state
                return sn, cap
            # Children lost for want of a slot: redo the segment at a bucket that holds twice the
            # population it reached (a growing blob, grow mode, fills one bucket after another).
            reached = int(np.asarray(state.agents.alive).sum(-1).max())
            cap = max(bucket_above(cap, full), capacity_for(2 * reached, full))
            start = self._placed(start, cap)

    def _placed(self, state, cap):
        """``state`` with ``cap`` slots on the devices of ``cap``'s program: as it is where it
        is already there (placed by ``prepare``, or a program's output, placed as its input
        was); else re-packed and placed, and always placed with several processes, whose
        outputs are gathered to the host (``to_host``)."""
        if cap != np.shape(state.agents.alive)[-1]:
            state = repack(state, cap)
        elif jax.process_count() == 1:
            return state
        return self.runner(cap).place(state, self.runner(cap).state_axes)

    def _prefetch(self, state, cap):
        """Load the program of bucket ``cap`` (the one a shrinking blob needs next) while this
        segment runs: its arguments are ``state``'s with ``cap`` agent slots."""
        spec = lambda x, shape: jax.ShapeDtypeStruct(shape, x.dtype, sharding=x.sharding)  # noqa: E731
        shaped = jax.tree_util.tree_map(lambda x: spec(x, x.shape), state)
        agents = jax.tree_util.tree_map(lambda x: spec(x, x.shape[:-1] + (cap,)), state.agents)
        self.runner(cap).prefetch(shaped.replace(agents=agents), self.run_keys)

    def collect(self) -> BatchResult:
        """The group's host-side result: the final state re-packed to full capacity (one
        canonical slot order), the snapshot series and frames, unpadded."""
        p, b, n = self.plan, len(self.seeds), len(self.padded)
        axes = self.runner(self.model.static.capacity).state_axes
        host = jax.tree_util.tree_map(lambda x, ax: np.asarray(x)[:b] if ax == 0 else np.asarray(x),
                                      repack(self.state, self.model.static.capacity), axes,
                                      is_leaf=lambda x: x is None)
        snaps = self.snaps
        t = np.concatenate([np.atleast_1d(s.t) for s in snaps])
        pop = np.concatenate([np.asarray(s.population).reshape(-1, n) for s in snaps])[:, :b].T
        mv = np.concatenate([np.asarray(s.moved).reshape(-1, n) for s in snaps])[:, :b].T
        occ = np.concatenate([_bt(s.occ, n) for s in snaps], 1)[:b] if p.frames else np.zeros((b, 0, 0, 0), bool)
        tr = (np.concatenate([_bt(s.trail, n) for s in snaps], 1)[:b] if p.field_frames
              else np.zeros((b, 0, 0, 0), np.float32))
        return BatchResult(self.seeds, host, t, pop, mv, occ, tr, axes, dict(self.timing))


def _concat(parts) -> BatchResult:
    """Results of consecutive groups as one; every state leaf but ``t`` gets the batch axis.
    Groups that ``until`` stopped early are padded to the longest with their last snapshot
    (a run that has stopped stays as it was), and ``run_steps`` records where each stopped."""
    def batched(r):
        return jax.tree_util.tree_map(lambda x, ax: x if ax == 0 else np.broadcast_to(x, (len(r.seeds),) + np.shape(x)),
                                      r.state, r.state_axes, is_leaf=lambda x: x is None)
    state = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *map(batched, parts))
    axes = jax.tree_util.tree_map(lambda _: 0, parts[0].state_axes, is_leaf=lambda x: x is None)
    longest = max(parts, key=lambda r: len(r.t))
    n = len(longest.t)

    def pad(a):   # (B, k, ...) -> (B, n, ...), repeating snapshot k - 1; empty frames stay empty
        if a.shape[1] in (0, n):
            return a
        return np.concatenate([a, np.repeat(a[:, -1:], n - a.shape[1], axis=1)], axis=1)

    def cat(f):
        return np.concatenate([pad(getattr(r, f)) for r in parts])
    steps = np.concatenate([np.full(len(r.seeds), int(r.t[-1])) for r in parts])
    return BatchResult([s for r in parts for s in r.seeds], state.replace(t=longest.state.t), longest.t,
                       cat("population"), cat("moved"), cat("occ"), cat("trail"), axes.replace(t=None),
                       run_steps=steps)


def _bt(x, b):
    """Snapshot frames (n, B, H, W) -> (B, n, H, W)."""
    x = np.asarray(x)
    return np.swapaxes(x.reshape((-1, b) + x.shape[-2:]), 0, 1)


def _host_snap(state, frames, field_frames):
    occ = np.asarray(state.occ)[None] if frames else np.zeros((1, state.occ.shape[0], 0, 0), bool)
    tr = np.asarray(state.trail)[None] if field_frames else np.zeros((1, state.occ.shape[0], 0, 0), np.float32)
    return Snapshots(np.asarray(state.t)[None], np.asarray(state.population)[None],
                     np.zeros((1, state.occ.shape[0]), np.float32), occ, tr)


def _progress(on, total, done, desc):
    if not on:
        return None
    return tqdm(total=total, initial=done, desc=desc, unit="chunk")
