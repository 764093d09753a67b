"""Batching and sharding: many (seed, parameter set) runs as one compiled program.

Only the parameter fields that differ across the batch get a batch axis; the step counter
``t`` never does, so the population tests stay real ``lax.cond``s under vmap.  With more
than one device the batch axis is sharded over a 1-D mesh (``jax.sharding``); for several
hosts call ``jax.distributed.initialize()`` first and every process sees the global mesh.
On several CPU devices a batch larger than the device count runs as consecutive groups of
one run per device (:func:`group_size_for`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
import time
import warnings

import jax
from jax.experimental import multihost_utils
import jax.numpy as jnp
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P
import numpy as np
from tqdm import tqdm

from ..errors import InputError
from ..model.params import Params
from ..model.state import Agents, State, dead_heading
from .checkpoint import ChunkStore
from .compile_cache import compiled, ensure_cache, prefetch
from .rollout import Snapshots, make_advance, seed_keys


def stack_params(plist) -> tuple[Params, Params]:
    """Stack parameter sets into one Params; fields equal across the list stay unbatched.

    Returns (params, axes) where ``axes`` holds 0 for batched fields and None otherwise."""
    leaves = [jax.tree_util.tree_leaves(p) for p in plist]
    treedef = jax.tree_util.tree_structure(plist[0])
    out, axes = [], []
    for col in zip(*leaves):
        col = [np.asarray(c) for c in col]
        if all(np.array_equal(col[0], c) for c in col[1:]):
            out.append(jnp.asarray(col[0]))
            axes.append(None)
        else:
            out.append(jnp.asarray(np.stack(col)))
            axes.append(0)
    return jax.tree_util.tree_unflatten(treedef, out), jax.tree_util.tree_unflatten(treedef, axes)


def state_axes(param_axes: Params) -> State:
    return State(agents=Agents(pos=0, heading=0, ids=0, alive=0, moved=0), occ=0, trail=0, t=None, overflow=0,
                 next_id=0, params=param_axes)


def mesh_for(n_devices=None) -> Mesh:
    devs = jax.devices()[: n_devices or len(jax.devices())]
    return Mesh(np.array(devs), ("batch",))


def to_host(x):
    """A device array as numpy.  With several processes (jax.distributed) a sharded array is
    gathered from all of them, so each process holds the whole batch and runs the same
    host-side logic (compaction, checkpoints, metrics) on the same values."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


def per_device(advance, mesh, axes):
    """``advance`` (batched state, (B, 2) key data) run by each device on its own shard of the
    batch (``jax.shard_map``), with no communication between them.  Partitioned by XLA
    instead, the sequential removal's while loops (population.remove) test their condition over
    the whole batch, an all-reduce at every test that makes the devices wait for each other:
    Fig. 1's step at 2,304 slots on 2 host devices took 0.81 against 0.92 ms, with the same
    bits (docs/performance.md, *How the stages are made fast*)."""
    spec = lambda ax: P("batch") if ax == 0 else P()  # noqa: E731
    state = jax.tree_util.tree_map(spec, axes, is_leaf=lambda x: x is None)
    frames = P(None, "batch")   # snapshots are (n, B, ...); t is the same on every device
    snaps = Snapshots(t=P(), population=frames, moved=frames, occ=frames, trail=frames)
    return jax.shard_map(advance, mesh=mesh, in_specs=(state, P("batch")), out_specs=(state, snaps),
                         check_vma=False)


def shard_batch(tree, axes, mesh):
    """Put batched leaves (axis 0) across the mesh's ``batch`` axis; replicate the rest.  One
    ``device_put`` for the whole tree: Fig. 1's state took 1.3 ms (4.2 ms from the host)
    against 2.9-3.6 ms (9.3 ms) leaf by leaf."""
    spec = lambda ax: NamedSharding(mesh, P("batch") if ax == 0 else P())  # noqa: E731
    shardings = jax.tree_util.tree_map(spec, axes, is_leaf=lambda x: x is None)
    return jax.device_put(tree, shardings)


@dataclasses.dataclass
class Batch:
    """Compiled vmapped init and advance for a model, a batch of params and a snapshot plan.

    ``run_init`` and ``run`` compile ahead of time on first use (loaded from the executable
    store when it holds the program, see compile_cache.py) and add the seconds spent compiling
    and running to ``timing`` (``compile_s``, ``run_s``); ``init`` and ``advance`` are the
    same functions jitted, for direct calls."""

    model: object
    param_axes: Params
    every: int
    n_snaps: int
    frames: bool = True
    field_frames: bool = False
    timing: dict = None
    n_devices: int = 1            # the batch axis is sharded over this many devices (place)

    def __post_init__(self):
        m = self.model
        sax = state_axes(self.param_axes)
        # Keys travel as raw uint32 key data (keys()), so that they shard like any array.
        self._init = jax.vmap(lambda k, p: m.init(jax.random.wrap_key_data(k), p),
                              in_axes=(0, self.param_axes), out_axes=sax)
        adv = make_advance(m.step, self.every, self.n_snaps, self.frames, self.field_frames, state_axes=sax)
        self._advance = lambda s, k: adv(s, jax.random.wrap_key_data(k))
        self.mesh = mesh_for(self.n_devices) if self.n_devices > 1 else None
        if self.mesh is not None:
            self._advance = per_device(self._advance, self.mesh, sax)
        self.init, self.advance = jax.jit(self._init), jax.jit(self._advance)
        self.state_axes = sax
        self.timing = {} if self.timing is None else self.timing
        self._exe, self._pending = {}, {}   # signature -> executable; -> Future of a loading one
        # What each traced function closes over (compile_cache.executable_key adds the arguments).
        self._closes_over = {"init": (m.fingerprint, repr(self.param_axes)),
                             "advance": (m.fingerprint, repr(self.param_axes), self.every, self.n_snaps,
                                         self.frames, self.field_frames)}

    def place(self, tree, axes):
        """``tree`` (a State with ``axes`` = state_axes, or keys with 0) sharded over the mesh,
        or on one device put there: so a re-packed (host) state and a program's own output
        have the same signature, and a bucket's program is fetched once (``_call``)."""
        return jax.device_put(tree) if self.mesh is None else shard_batch(tree, axes, self.mesh)

    @staticmethod
    def _signature(name, args):
        return (name, jax.tree_util.tree_structure(args),
                tuple((x.shape, getattr(x, "sharding", None)) for x in jax.tree_util.tree_leaves(args)))

    def _call(self, name, fn, *args):
        sig = self._signature(name, args)
        t0 = time.perf_counter()
        if sig not in self._exe:
            pending = self._pending.pop(sig, None)
            loaded = pending.result() if pending is not None else None
            self._exe[sig] = compiled(fn, args, (name, self._closes_over[name]), loaded)
            t1 = time.perf_counter()
            self.timing["compile_s"] = self.timing.get("compile_s", 0.0) + t1 - t0
            t0 = t1
        out = self._exe[sig](*args)
        jax.block_until_ready(out)
        if jax.process_count() > 1:   # every process gets the whole batch (see to_host)
            out = jax.tree_util.tree_map(to_host, out)
        self.timing["run_s"] = self.timing.get("run_s", 0.0) + time.perf_counter() - t0
        return out

    def run_init(self, init_keys, params):
        return self._call("init", self._init, init_keys, params)

    def run(self, state, run_keys):
        return self._call("advance", self._advance, state, run_keys)

    def prefetch(self, state, run_keys):
        """Start loading ``run``'s program for arguments of these shapes and shardings (arrays
        or ``jax.ShapeDtypeStruct``s) from the executable store on a background thread, so that
        a later ``run`` need not wait for it (compile_cache.prefetch); a program the store does
        not hold is compiled by that ``run`` as before."""
        args = (state, run_keys)
        sig = self._signature("advance", args)
        if sig not in self._exe and sig not in self._pending:
            self._pending[sig] = prefetch(args, ("advance", self._closes_over["advance"]))

    def keys(self, seeds):
        """(init, run) key data, each (B, 2) uint32 numpy, of rollout.seed_keys."""
        ks = [seed_keys(int(s)) for s in seeds]
        return tuple(np.stack([np.asarray(jax.random.key_data(k[i])) for k in ks]) for i in (0, 1))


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


def repack(state: State, capacity: int) -> State:
    """Host-side (numpy): every run's live agents in id order in the first slots of
    ``capacity`` slots, dead slots zero.  Results do not depend on the slot order (rng.py),
    so this changes nothing but the cost of the steps that follow."""
    alive = np.asarray(state.agents.alive)
    ids = np.asarray(state.agents.ids)
    n_live = int(alive.sum(-1).max()) if alive.size else 0
    if n_live > capacity:
        raise ValueError(f"{n_live} live agents do not fit {capacity} slots")
    # Live first, by id; the key is 64-bit so that dead slots (key 2**32 + slot) sort last.
    key = np.where(alive, ids.astype(np.int64), (1 << 32) + np.arange(alive.shape[-1]))
    order = np.argsort(key, axis=-1, kind="stable")[..., :capacity]
    live = np.take_along_axis(alive, order, axis=-1)
    out = {}
    for f in (f.name for f in dataclasses.fields(Agents)):   # every field has the agent axis last
        x = np.asarray(getattr(state.agents, f))
        vector = x.ndim > alive.ndim                      # pos, heading: (..., 2, C)
        x = np.take_along_axis(x, order[..., None, :] if vector else order, axis=-1)
        # Dead slots as init_state leaves them: zero, heading +x (state.dead_heading).
        empty = np.zeros(x.shape[:-1] + (capacity,), x.dtype)
        if f == "heading":
            empty[...] = dead_heading(capacity, np)
        x = np.where(live[..., None, :] if vector else live, x, empty[..., :x.shape[-1]])
        out[f] = np.concatenate([x, empty[..., x.shape[-1]:]], -1)
    return state.replace(agents=Agents(**out))


def with_slots(state: State, capacity: int) -> State:
    """A state of ``state``'s structure, shapes and dtypes with ``capacity`` agent slots, every
    agent field zero: the template a checkpoint saved at that capacity is read into.  (Not
    :func:`repack`, which must fit the live agents: a run resumed after compaction holds fewer
    slots than its initial blob has agents.)"""
    agents = {f.name: np.zeros(np.shape(x)[:-1] + (capacity,), x.dtype)
              for f in dataclasses.fields(Agents) for x in [getattr(state.agents, f.name)]}
    return state.replace(agents=Agents(**agents))


COMPACT_STEPS = 250   # ours: steps between compaction decisions (a segment of a chunk)


BUCKET_RATIO = math.sqrt(2)   # ours: between capacity buckets (finer fits the blob closer, at a compile each)
BUCKET_ALIGN = 128            # ours: bucket sizes are multiples of this (XLA:CPU ran odd sizes 1.5x slower)


@functools.lru_cache(maxsize=None)
def buckets(full) -> tuple:
    """The capacity buckets for ``full`` slots, descending: ``full``, then ``full /
    BUCKET_RATIO**k`` rounded up to a multiple of BUCKET_ALIGN, down to BUCKET_ALIGN."""
    out, k = [full], 1
    while out[-1] > BUCKET_ALIGN:
        c = min(full, math.ceil(full / BUCKET_RATIO ** k / BUCKET_ALIGN) * BUCKET_ALIGN)
        if c < out[-1]:
            out.append(c)
        k += 1
    return tuple(out)


def capacity_for(n_live, full):
    """The least bucket that holds ``n_live`` agents with Model.build's headroom for divisions
    (5 % + 64)."""
    need = int(n_live * 1.05) + 64
    return min((c for c in buckets(full) if c >= need), default=full)


def bucket_above(cap, full):
    """The next bucket up from ``cap`` (``full`` at most)."""
    return min((c for c in buckets(full) if c > cap), default=full)


def bucket_below(cap, full):
    """The next bucket down from ``cap`` (the least bucket at least)."""
    return max((c for c in buckets(full) if c < cap), default=buckets(full)[-1])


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
