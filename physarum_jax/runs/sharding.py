"""Sharding a batch: parameter sets stacked with a batch axis only where they differ, the
state's batch axes, a 1-D device mesh over the batch axis (``jax.sharding``), and the
host-side gather of a multi-process result."""
from __future__ import annotations

import jax
from jax.experimental import multihost_utils
import jax.numpy as jnp
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P
import numpy as np

from ..model.params import Params
from ..model.state import Agents, State
from .rollout import Snapshots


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
