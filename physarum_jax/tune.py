"""Evolution-strategies tuning with optax.

Spec (TOML, paths relative to it)::

    arena = "../arenas/fig1.png"
    steps = 3000               # the budget: the objective is read at this step
    generations = 8
    pairs = 4                  # antithetic pairs per generation
    seeds = 1                  # seeds per candidate (fresh every generation)
    sigma = 0.1                # perturbation, in units of each parameter's [lo, hi] range
    learning_rate = 0.1        # adam
    penalty = 1.0              # objective = octile length_ratio, or 1 + penalty with no path
    heldout_seeds = 8
    [tune]
    sensor_offset = { init = 7.0, lo = 3.0, hi = 12.0 }

Each generation is one vmapped batch of 2 * pairs * seeds runs; the objective comes from the
JAX-native metrics of the final states (no host analysis in the loop).  The ES gradient uses
centred-rank fitness shaping; optax's adam takes the step in normalised coordinates.
"""
from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
from jax.scipy.stats import rankdata
import numpy as np
import optax
from tqdm import tqdm

from .arena import load_arena
from .batch import run_batch
from .errors import InputError
from .io import check_out, make_folder, read_toml, write_json
from .params import INT_PARAMS, PAPER_DEFAULTS, check_param_overrides
from .report import seed_metrics
from .spec import OPTIONAL, REQUIRED, resolve_file, validate
from .stats.metrics import ArenaOptimum
from .stats.native import make_headline
from .step import Model

# key: (kind for spec.check, lo, hi, default).
SCHEMA = {"arena": ("str", None, None, REQUIRED), "steps": ("int", 1, 2 ** 31 - 1, REQUIRED),
          "generations": ("int", 1, 10 ** 6, 8), "pairs": ("int", 1, 10 ** 6, 4), "seeds": ("int", 1, 10 ** 6, 1),
          "sigma": ("float", 1e-9, 1e3, 0.1), "learning_rate": ("float", 1e-9, 1e3, 0.1),
          "penalty": ("float", 0.0, 1e6, 1.0), "heldout_seeds": ("int", 1, 10 ** 6, 8),
          "population": ("int", 1, 2 ** 31 - 1, OPTIONAL), "seed": ("int", 0, 2 ** 32 - 1, 0),
          "tune": ("table", None, None, REQUIRED), "params": ("table", None, None, {})}


def load_tune_spec(path):
    path = Path(path)
    spec = validate(path, read_toml(path, "tune spec"), SCHEMA)
    spec["arena"] = resolve_file(path, spec["arena"], "arena")
    check_param_overrides(path, spec["params"], "[params]")
    if not spec["tune"]:
        raise InputError(path, "[tune] names no parameter")
    for name, d in spec["tune"].items():
        where = f"[tune].{name}"
        if name not in PAPER_DEFAULTS or name in INT_PARAMS:
            raise InputError(path, f"{name!r} is not a continuous model parameter", where)
        if not isinstance(d, dict) or set(d) - {"init", "lo", "hi"} or not {"lo", "hi"} <= set(d):
            raise InputError(path, "expected { init = x, lo = a, hi = b }", where)
        d.setdefault("init", PAPER_DEFAULTS[name][0])
        for k in ("init", "lo", "hi"):
            check_param_overrides(path, {name: d[k]}, where)
        if not d["lo"] < d["hi"] or not d["lo"] <= d["init"] <= d["hi"]:
            raise InputError(path, f"need lo < hi and lo <= init <= hi, got {d}", where)
    return spec


def centred_ranks(x):
    """Ranks scaled to [-0.5, 0.5] (fitness shaping); tied values share their mean rank, so
    equal objectives carry no signal (all ties: all zero, and the ES step is zero)."""
    return (rankdata(x, method="average").astype(jnp.float32) - 1.0) / (x.size - 1) - 0.5


def es_gradient(objective, eps, sigma):
    """Antithetic ES gradient from objectives (2P,) = [f(+eps_i) ..., f(-eps_i) ...] and eps (P, D)."""
    p = eps.shape[0]
    r = centred_ranks(objective)
    return ((r[:p] - r[p:])[:, None] * eps).sum(0) / (2 * p * sigma)


class Tuner:
    def __init__(self, spec):
        self.spec = spec
        self.arena = load_arena(spec["arena"], population=spec.get("population"))
        if self.arena.n_sources < 2:   # the objective is the path between sources 1 and 2
            raise InputError(spec["arena"], f"has {self.arena.n_sources} source; tuning needs two (the objective "
                             "is the path between sources 1 and 2)")
        self.model = Model.build(self.arena)
        self.names = list(spec["tune"])
        self.lo = np.array([spec["tune"][n]["lo"] for n in self.names], np.float32)
        self.hi = np.array([spec["tune"][n]["hi"] for n in self.names], np.float32)
        self.headline = jax.vmap(make_headline(self.arena))

    def to_params(self, z):
        vals = self.lo + np.clip(np.asarray(z), 0, 1) * (self.hi - self.lo)
        return {n: float(v) for n, v in zip(self.names, vals)}

    def objective(self, param_dicts, seeds, frames=False):
        """Objective per run (lower is better) from native metrics of the final states."""
        base = self.spec.get("params", {})
        plist = [self.model.params({**base, **d}) for d in param_dicts]
        res = run_batch(self.model, plist, seeds, self.spec["steps"], self.spec["steps"], frames=frames)
        h = self.headline(jnp.asarray(res.state.occ))
        # A blob that is not a thin network (filled, barely shrunk) scores as no path.
        f = jnp.where(h["path_found"], h["octile_ratio"], 1.0 + self.spec["penalty"])
        return np.asarray(f), res

    def run(self, progress=True, log=None):
        s = self.spec
        d = len(self.names)
        z = jnp.asarray([(s["tune"][n]["init"] - lo) / (hi - lo) for n, lo, hi in zip(self.names, self.lo, self.hi)])
        opt = optax.adam(s["learning_rate"])
        state = opt.init(z)
        rng = np.random.default_rng(s["seed"])
        history = []
        it = range(s["generations"])
        if progress:
            it = tqdm(it, desc="tune", unit="gen")
        for g in it:
            eps = rng.standard_normal((s["pairs"], d)).astype(np.float32)
            cand = np.concatenate([z + s["sigma"] * eps, z - s["sigma"] * eps])
            seeds = [int(x) for x in rng.integers(0, 2**31 - 1, s["seeds"])]
            dicts = [self.to_params(c) for c in cand for _ in seeds]
            f, _ = self.objective(dicts, seeds * len(cand))
            f_cand = f.reshape(len(cand), len(seeds)).mean(1)
            if np.ptp(f_cand) > 0:   # equal objectives carry no information: no step at all
                grad = es_gradient(jnp.asarray(f_cand), jnp.asarray(eps), s["sigma"])
                upd, state = opt.update(grad, state, z)
                z = jnp.clip(optax.apply_updates(z, upd), 0.0, 1.0)
            row = {"generation": g, "mean_objective": float(f_cand.mean()), "best_objective": float(f_cand.min()),
                   "params": self.to_params(z)}
            history.append(row)
            if log:
                log(row)
        return self.to_params(z), history

    def heldout(self, tuned: dict):
        """Defaults vs tuned on held-out seeds: native objective and host Euclidean metrics."""
        n = self.spec["heldout_seeds"]
        seeds = list(range(10**6, 10**6 + n))   # never drawn in training (those are random 31-bit)
        defaults = {k: self.spec["tune"][k]["init"] for k in self.names}
        out = {}
        opt = ArenaOptimum(self.arena)
        for label, d in (("defaults", defaults), ("tuned", tuned)):
            f, res = self.objective([d] * n, seeds, frames=True)
            rows = seed_metrics(res, opt)
            ratios = [r["length_ratio"] for r in rows if r.get("length_ratio") is not None]
            out[label] = {"params": d, "objective_mean": float(np.mean(f)), "objective": f.tolist(),
                          "path_found_fraction": float(np.mean([bool(r["path_found"]) for r in rows])),
                          "median_length_ratio": float(np.median(ratios)) if ratios else None}
        return out




def _cmd(args):
    check_out(args.out)
    spec = load_tune_spec(args.spec)
    tuner = Tuner(spec)
    out = Path(args.out)
    make_folder(out)
    tuned, hist = tuner.run(progress=not args.quiet, log=lambda r: print(json.dumps(r), flush=True))
    held = tuner.heldout(tuned)
    result = {"spec": {k: v for k, v in spec.items()}, "history": hist, "tuned": tuned, "heldout": held}
    write_json(out / "tune.json", result)
    print(json.dumps(held, indent=1))
