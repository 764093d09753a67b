"""Compaction's capacities: the ladder of agent-slot buckets a shrinking (or growing) blob
steps through, and the host-side repacking of a state into a bucket.  Each bucket is one
compiled program; results never depend on the bucket (rng.py draws by agent id)."""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..model.state import Agents, State, dead_heading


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
