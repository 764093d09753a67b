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
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from .params import Params
from .rollout import Snapshots, make_advance, seed_keys
from .state import State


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
    return State(pos=0, heading=0, alive=0, moved=0, occ=0, trail=0, t=None, overflow=0, params=param_axes)


def snapshot_axes() -> Snapshots:
    return Snapshots(t=None, population=1, moved=1, occ=1, trail=1)


def mesh_for(n_devices=None) -> Mesh:
    devs = jax.devices()[: n_devices or len(jax.devices())]
    return Mesh(np.array(devs), ("batch",))


def shard_batch(tree, axes, mesh):
    """Put batched leaves (axis 0) across the mesh's ``batch`` axis; replicate the rest."""
    def put(x, ax):
        spec = P("batch") if ax == 0 else P()
        return jax.device_put(x, NamedSharding(mesh, spec))
    return jax.tree_util.tree_map(put, tree, axes, is_leaf=lambda x: x is None)


@dataclasses.dataclass
class Batch:
    """Compiled vmapped init and advance for a model, a batch of params and a snapshot plan."""

    model: object
    param_axes: Params
    every: int
    n_snaps: int
    frames: bool = True
    field_frames: bool = False

    def __post_init__(self):
        m = self.model
        sax = state_axes(self.param_axes)
        self.init = jax.jit(jax.vmap(lambda k, p: m.init(k, p), in_axes=(0, self.param_axes), out_axes=sax))
        adv = make_advance(m.step, self.every, self.n_snaps, self.frames, self.field_frames)
        self.advance = jax.jit(jax.vmap(adv, in_axes=(sax, 0), out_axes=(sax, snapshot_axes())))
        self.state_axes = sax

    def keys(self, seeds):
        ks = [seed_keys(int(s)) for s in seeds]
        return jnp.stack([k[0] for k in ks]), jnp.stack([k[1] for k in ks])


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


def divisor_at_most(n, k):
    """The largest divisor of ``n`` that is at most ``k``."""
    return max(d for d in range(1, min(n, k) + 1) if n % d == 0)


def group_size_for(n_runs, n_devices, platform):
    """Runs per compiled batch.  On several CPU devices, one run per device: a group of as many
    runs as devices, groups in sequence (README, Performance: with more devices than cores,
    several runs per device ran 2.5x slower than one).  Elsewhere, the whole batch at once."""
    if platform == "cpu" and 1 < n_devices < n_runs:
        return n_devices
    return n_runs


def run_batch(model, params, seeds, steps, every, *, chunk_steps=1000, frames=True, field_frames=False,
              progress=False, checkpoint_dir=None, n_devices=None, desc="simulate", group_size=None,
              until=None) -> BatchResult:
    """Run ``len(seeds)`` simulations as vmapped (and, on several devices, sharded) batches.

    ``params``: one Params for all, or a list (one per seed).  ``steps`` must be a multiple of
    ``every``.  Work is done in chunks of about ``chunk_steps``; with ``checkpoint_dir`` each
    finished chunk is saved and a rerun with the same arguments resumes after the last one.
    Runs are made ``group_size`` at a time (default :func:`group_size_for`); results do not
    depend on it.  ``until(t, occ) -> bool``, called after each chunk with the snapshot steps
    (n,) and frames (B, n, H, W) so far, stops a group early when it returns True (the result
    then ends at that chunk; a resumed run stops at the same chunk).
    """
    from .errors import InputError

    seeds = [int(s) for s in seeds]
    if steps % every:
        raise InputError("--steps", f"steps ({steps}) must be a multiple of the snapshot interval ({every})")
    plist = list(params) if isinstance(params, (list, tuple)) else [params] * len(seeds)
    if len(plist) != len(seeds):
        raise ValueError("one parameter set per seed")
    ndev = n_devices or len(jax.devices())
    size = group_size or group_size_for(len(seeds), ndev, jax.devices()[0].platform)
    if size >= len(seeds):
        return _run_group(model, plist, seeds, steps, every, chunk_steps, frames, field_frames, progress,
                          checkpoint_dir, ndev, desc, {}, until)
    runners, parts = {}, []
    starts = range(0, len(seeds), size)
    for k, lo in enumerate(starts):
        ck = None if checkpoint_dir is None else Path(checkpoint_dir) / f"group_{k:04d}"
        parts.append(_run_group(model, plist[lo:lo + size], seeds[lo:lo + size], steps, every, chunk_steps,
                                frames, field_frames, progress, ck, ndev, f"{desc} {k + 1}/{len(starts)}", runners,
                                until))
    return _concat(parts)


def _run_group(model, plist, seeds, steps, every, chunk_steps, frames, field_frames, progress, checkpoint_dir,
               ndev, desc, runners, until=None) -> BatchResult:
    """One compiled batch of runs; ``runners`` caches compiled programs across groups."""
    from .checkpoint import ChunkStore

    if len(seeds) < ndev:
        ndev = len(seeds)   # a batch smaller than the mesh: one run per device, no padding
    pad = (-len(seeds)) % ndev
    pseeds, pplist = seeds + seeds[-1:] * pad, list(plist) + list(plist[-1:]) * pad
    pbatch, axes = stack_params(pplist)
    batched = [f for f in ("division_interval", "removal_interval") if getattr(axes, f) == 0]
    if batched:   # the step tests them with lax.cond, which vmap turns into running both branches
        import warnings
        warnings.warn(f"{', '.join(batched)} differ across the batch: every run then pays for division and removal "
                      "on every step; batch runs with equal intervals together for speed", stacklevel=3)
    n_total = steps // every
    n_chunk = divisor_at_most(n_total, max(1, chunk_steps // every))
    key = (repr(axes), len(pseeds), n_chunk)
    if key not in runners:
        runners[key] = Batch(model, axes, every, n_chunk, frames, field_frames)
    runner = runners[key]
    init_keys, run_keys = runner.keys(pseeds)
    store = ChunkStore(checkpoint_dir, model, pseeds, pplist, steps, every, n_chunk) if checkpoint_dir else None

    mesh = mesh_for(ndev) if ndev > 1 else None
    state, done, snaps = None, 0, []
    if store is not None:
        state, done, snaps = store.resume(lambda: runner.init(init_keys, pbatch))
    if state is None:
        state = runner.init(init_keys, pbatch)
        snaps = [_host_snap(state, frames, field_frames)]
        done = 0
        if store is not None:
            store.save_initial(snaps[0])
    if mesh is not None:
        state = shard_batch(state, runner.state_axes, mesh)
        run_keys = shard_batch(run_keys, 0, mesh)

    n_chunks = n_total // n_chunk
    bar = _progress(progress, n_chunks, done, desc)
    b = len(seeds)

    def stop():
        if until is None:
            return False
        t = np.concatenate([np.atleast_1d(s.t) for s in snaps])
        return bool(until(t, np.concatenate([_bt(s.occ, len(pseeds)) for s in snaps], 1)[:b]))

    for i in range(done, n_chunks):
        if stop():
            break
        state, sn = runner.advance(state, run_keys)
        if not bool(jnp.all(jnp.isfinite(state.trail))):   # never yield metrics of a broken field
            from .errors import InputError
            raise InputError("parameters", f"the field became non-finite by step {int(state.t)}; a parameter "
                             "or event factor is too large for float32")
        sn = jax.tree_util.tree_map(np.asarray, sn)
        snaps.append(sn)
        if store is not None:
            store.save(i, state, sn)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(t=int(state.t), alive=int(np.asarray(state.population).mean()))
    if bar is not None:
        bar.close()

    host = jax.tree_util.tree_map(lambda x, ax: np.asarray(x)[:b] if ax == 0 else np.asarray(x),
                                  state, runner.state_axes, is_leaf=lambda x: x is None)
    t = np.concatenate([np.atleast_1d(s.t) for s in snaps])
    pop = np.concatenate([np.asarray(s.population).reshape(-1, len(pseeds)) for s in snaps])[:, :b].T
    mv = np.concatenate([np.asarray(s.moved).reshape(-1, len(pseeds)) for s in snaps])[:, :b].T
    occ = np.concatenate([_bt(s.occ, len(pseeds)) for s in snaps], 1)[:b] if frames else np.zeros((b, 0, 0, 0), bool)
    tr = (np.concatenate([_bt(s.trail, len(pseeds)) for s in snaps], 1)[:b] if field_frames
          else np.zeros((b, 0, 0, 0), np.float32))
    return BatchResult(seeds, host, t, pop, mv, occ, tr, runner.state_axes)


def _concat(parts) -> BatchResult:
    """Results of consecutive groups as one; every state leaf but ``t`` gets the batch axis."""
    def batched(r):
        return jax.tree_util.tree_map(lambda x, ax: x if ax == 0 else np.broadcast_to(x, (len(r.seeds),) + np.shape(x)),
                                      r.state, r.state_axes, is_leaf=lambda x: x is None)
    state = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *map(batched, parts))
    axes = jax.tree_util.tree_map(lambda _: 0, parts[0].state_axes, is_leaf=lambda x: x is None)
    cat = lambda f: np.concatenate([getattr(r, f) for r in parts])
    return BatchResult([s for r in parts for s in r.seeds], state.replace(t=parts[0].state.t), parts[0].t,
                       cat("population"), cat("moved"), cat("occ"), cat("trail"), axes.replace(t=None))


def _bt(x, b):
    """Snapshot frames (n, B, H, W) -> (B, n, H, W)."""
    x = np.asarray(x)
    return np.swapaxes(x.reshape((-1, b) + x.shape[-2:]), 0, 1)


def _host_snap(state, frames, field_frames):
    occ = np.asarray(state.occ)[None] if frames else np.zeros((1, state.pos.shape[0], 0, 0), bool)
    tr = np.asarray(state.trail)[None] if field_frames else np.zeros((1, state.pos.shape[0], 0, 0), np.float32)
    return Snapshots(np.asarray(state.t)[None], np.asarray(state.population)[None],
                     np.zeros((1, state.pos.shape[0]), np.float32), occ, tr)


def _progress(on, total, done, desc):
    if not on:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=done, desc=desc, unit="chunk")
