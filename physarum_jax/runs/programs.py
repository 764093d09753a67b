"""A batch's compiled programs: the vmapped init and advance of a model for a batch of
parameter sets and a snapshot plan, compiled ahead of time (or loaded from the program
store, compile_cache.py) and timed."""
from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from ..model.params import Params
from .compile_cache import compiled, prefetch
from .rollout import make_advance, seed_keys
from .sharding import mesh_for, per_device, shard_batch, state_axes, to_host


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
