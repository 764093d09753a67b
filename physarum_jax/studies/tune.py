"""Tuning continuous parameters with evolution strategies from evosax.

Spec (TOML, paths relative to it)::

    arena = "../arenas/fig1.png"   # or a list: every candidate runs on each, the objective pooled
    steps = 3000               # the budget: the objective is read at this step
    strategy = "cma_es"        # cma_es | open_es | snes | pgpe | random_search
    generations = 8
    population_size = 8        # candidates per generation (even for open_es and pgpe)
    seeds = 2                  # seeds per candidate: the same for every candidate of a generation
    sigma = 0.15               # initial search width, in units of each parameter's [lo, hi]
    learning_rate = 0.1        # open_es (optax.adam) and pgpe
    penalty = 1.0              # objective.py: no path scores above 1 + penalty
    validation_seeds = 4       # each generation's best candidate is re-evaluated on these
    heldout_seeds = 16         # best, last and defaults are compared on these at the end
    best_rule = "pooled"       # or "every_arena": a best must also be no worse than the defaults on each arena
    seed = 0
    [tune]
    sensor_offset = { init = 7.0, lo = 3.0, hi = 12.0 }

Each generation is one vmapped batch of ``population_size * seeds`` runs, scored by the
JAX-native objective of their final frames (``objective.py``), in normalised coordinates
(each parameter's [lo, hi] mapped to [0, 1]). Within a generation every candidate sees the
same seeds (common random numbers), and every generation draws fresh ones. The fitness
shaping is the strategy's own. The best candidate is the one with the lowest mean over the
validation seeds, which are the same for every generation; the initial point is evaluated on
them first, so the best is never worse than the start there.  With several arenas and
``best_rule = "every_arena"`` a candidate becomes the best only if, in addition, its validation
mean on each arena is no worse than the defaults' there: a pooled mean can otherwise buy large
gains on some arenas with a loss on another.  The defaults then also run on each generation's
seeds; the candidate re-evaluated is the best of those no worse than them on each arena, and
the strategy ranks those first (by pooled mean), the others after them by how much worse they
are (Deb's feasibility rule). At the end, best, last (the
strategy's mean; for random search, the best) and the defaults (the ``init`` values, the
paper's unless the spec says otherwise) are compared on held-out seeds, with paired
t-intervals. Where the best does not beat the defaults, the output says so in one line and
recommends the defaults.

The run is resumable: after every generation the strategy's state, the history and the best
go to ``OUT/checkpoint/``, keyed by the spec's content; the same command resumes with
bit-identical results.
"""
from __future__ import annotations

import json
from pathlib import Path
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from ..errors import InputError
from ..io import OutputLock, check_out, read_toml, write_json
from ..model.arena import load_arena
from ..model.params import INT_PARAMS, PAPER_DEFAULTS, check_param_overrides
from ..model.step import Model
from ..runs.batch import divisor_at_most, run_batch
from ..runs.capacity import COMPACT_STEPS
from ..runs.checkpoint import discard
from ..spec import OPTIONAL, REQUIRED, resolve_file, validate
from ..stats.metrics import ArenaOptimum
from ..stats.report import seed_metrics
from .objective import make_objective
from .tune_record import Checkpoint, compare, write_generations

STRATEGIES = ("cma_es", "open_es", "snes", "pgpe", "random_search")
BEST_RULES = ("pooled", "every_arena")
# key: (kind for spec.check, lo, hi, default).
SCHEMA = {"arena": (None, None, None, REQUIRED), "steps": ("int", 1, 2 ** 31 - 1, REQUIRED),
          "strategy": ("str", None, None, "cma_es"), "generations": ("int", 1, 10 ** 6, 8),
          "population_size": ("int", 2, 10 ** 5, 8), "seeds": ("int", 1, 10 ** 5, 2),
          "sigma": ("float", 1e-6, 10.0, 0.15), "learning_rate": ("float", 1e-9, 1e3, 0.1),
          "penalty": ("float", 0.0, 1e6, 1.0), "validation_seeds": ("int", 1, 10 ** 5, 4),
          "heldout_seeds": ("int", 2, 10 ** 5, 16), "population": ("int", 1, 2 ** 31 - 1, OPTIONAL),
          "seed": ("int", 0, 2 ** 31 - 1, 0), "tune": ("table", None, None, REQUIRED),
          "params": ("table", None, None, {}), "best_rule": ("str", None, None, "pooled")}
VALIDATION0, HELDOUT0 = 2 * 10 ** 6, 10 ** 6   # first seed of each fixed set; training seeds are drawn anew


def load_tune_spec(path):
    path = Path(path)
    spec = validate(path, read_toml(path, "tune spec"), SCHEMA)
    a = spec["arena"]
    if not (isinstance(a, str) or (isinstance(a, list) and a and all(isinstance(x, str) for x in a))):
        raise InputError(path, f"must be a file name or a non-empty list of them, got {a!r}", "arena")
    spec["arena"] = (
        resolve_file(path, a, "arena") if isinstance(a, str) else [resolve_file(path, x, "arena") for x in a]
    )
    if spec["strategy"] not in STRATEGIES:
        raise InputError(
            path, f"unknown strategy {spec['strategy']!r}; choose from {', '.join(STRATEGIES)}", "strategy"
        )
    if spec["best_rule"] not in BEST_RULES:
        raise InputError(path, f"unknown best_rule {spec['best_rule']!r}; choose from {', '.join(BEST_RULES)}",
                         "best_rule")
    if spec["strategy"] in ("open_es", "pgpe") and spec["population_size"] % 2:
        raise InputError(path, f"{spec['strategy']} samples antithetic pairs: population_size must be even, "
                         f"got {spec['population_size']}", "population_size")
    check_param_overrides(path, spec["params"], "[params]")
    if not spec["tune"]:
        raise InputError(path, "[tune] names no parameter")
    for name, d in spec["tune"].items():
        where = f"[tune].{name}"
        if name not in PAPER_DEFAULTS or name in INT_PARAMS:
            raise InputError(path, f"{name!r} is not a continuous model parameter", where)
        if not isinstance(d, dict) or set(d) - {"init", "lo", "hi"} or not {"lo", "hi"} <= set(d):
            raise InputError(path, "expected { init = x, lo = a, hi = b }", where)
        d.setdefault("init", spec["params"].get(name, PAPER_DEFAULTS[name][0]))
        for k in ("init", "lo", "hi"):
            check_param_overrides(path, {name: d[k]}, where)
        if not d["lo"] < d["hi"] or not d["lo"] <= d["init"] <= d["hi"]:
            raise InputError(path, f"need lo < hi and lo <= init <= hi, got {d}", where)
    return spec


def _evosax():
    try:
        import evosax.algorithms as algorithms
    except ImportError:
        raise InputError("tune", "needs evosax: pip install 'physarum-jax[tune]'") from None
    return algorithms


def make_strategy(name, dims, population_size, sigma, learning_rate):
    """(evosax strategy, its params) searching ``dims`` normalised coordinates."""
    algorithms = _evosax()
    solution = jnp.zeros(dims)
    if name == "cma_es":
        es = algorithms.CMA_ES(population_size, solution)
        return es, es.default_params.replace(std_init=sigma)
    if name == "open_es":
        es = algorithms.Open_ES(population_size, solution, optimizer=optax.adam(learning_rate),
                                std_schedule=optax.constant_schedule(sigma))
        return es, es.default_params
    if name == "snes":
        es = algorithms.SNES(population_size, solution)
        return es, es.default_params.replace(std_init=sigma)
    if name == "pgpe":
        es = algorithms.PGPE(population_size, solution, optimizer=optax.adam(learning_rate))
        return es, es.default_params.replace(std_init=sigma)
    if name == "random_search":
        es = algorithms.RandomSearch(population_size, solution,
                                     sampling_fn=lambda key: jax.random.uniform(key, (dims,)))
        return es, es.default_params
    raise InputError("strategy", f"unknown strategy {name!r}; choose from {', '.join(STRATEGIES)}")


class Tuner:
    """One tuning run.  ``spec["arena"]`` is one arena file or a list: with a list, every
    candidate runs on every arena with the same seeds, and its objective is the mean over
    arenas and seeds (the held-out comparison pairs runs by arena and seed)."""

    def __init__(self, spec):
        self.spec = spec
        self.files = spec["arena"] if isinstance(spec["arena"], list) else [spec["arena"]]
        self.arenas = [load_arena(f, population=spec.get("population")) for f in self.files]
        for f, arena in zip(self.files, self.arenas):
            if arena.n_sources < 2:   # the objective is the path between sources 1 and 2
                raise InputError(f, f"has {arena.n_sources} source; tuning needs two (the objective "
                                 "is the path between sources 1 and 2)")
        self.models = [Model.build(a) for a in self.arenas]
        self.names = list(spec["tune"])
        self.lo = np.array([spec["tune"][n]["lo"] for n in self.names], np.float32)
        self.hi = np.array([spec["tune"][n]["hi"] for n in self.names], np.float32)
        self.z0 = self.to_point({n: spec["tune"][n]["init"] for n in self.names})
        self.scores = [jax.jit(jax.vmap(make_objective(a, spec["penalty"]))) for a in self.arenas]
        self.es, self.es_params = make_strategy(spec["strategy"], len(self.names), spec["population_size"],
                                                spec["sigma"], spec["learning_rate"])

    def to_point(self, params):
        """The point in normalised coordinates of a dict of the tuned parameters' values."""
        return np.array([(params[n] - lo) / (hi - lo) for n, lo, hi in zip(self.names, self.lo, self.hi)],
                        np.float32)

    def to_params(self, z):
        """Model parameters of a point in normalised coordinates (clipped into [lo, hi])."""
        vals = self.lo + np.clip(np.asarray(z, np.float32), 0, 1) * (self.hi - self.lo)
        return {n: float(v) for n, v in zip(self.names, vals)}

    def objective(self, param_dicts, seeds, frames=False):
        """Objective per run (lower is better) from the final frames, and the batch results:
        every (parameters, seed) pair on every arena, one batch per arena, so the objectives are
        (arenas * len(seeds),), arena by arena, with one batch result per arena."""
        base = self.spec.get("params", {})
        steps = self.spec["steps"]
        # Snapshots about COMPACT_STEPS apart, so the batch compacts as the blob shrinks (with one
        # snapshot at the end it ran at full capacity throughout); the final states are the same.
        every = divisor_at_most(steps, COMPACT_STEPS)
        fs, results = [], []
        for model, score in zip(self.models, self.scores):
            res = run_batch(model, [model.params({**base, **d}) for d in param_dicts], seeds, steps, every,
                            frames=frames)
            fs.append(np.asarray(score(jnp.asarray(res.state.occ))["objective"]))
            results.append(res)
        return np.concatenate(fs), results

    def evaluate(self, points, seeds):
        """(len(points), arenas * len(seeds)) objectives of every point on every arena and seed."""
        dicts = [self.to_params(z) for z in points for _ in seeds]
        f, _ = self.objective(dicts, list(seeds) * len(points))
        f = np.asarray(f, np.float64).reshape(-1, len(points), len(seeds))   # (arenas, points, seeds)
        return f.transpose(1, 0, 2).reshape(len(points), -1)

    def training_seeds(self, generation):
        rng = np.random.default_rng([self.spec["seed"], generation])
        return [int(s) for s in rng.integers(0, VALIDATION0, self.spec["seeds"])]

    def validation_seeds(self):
        return list(range(VALIDATION0, VALIDATION0 + self.spec["validation_seeds"]))

    def fresh(self):
        """The strategy's initial state and the tuning record before any generation."""
        key = jax.random.key(self.spec["seed"])
        state = self.es.init(key, jnp.asarray(self.z0), self.es_params)
        f = self.evaluate([self.z0], self.validation_seeds())
        return state, {"generations_done": 0, "history": [],
                       "evaluations": self.spec["validation_seeds"] * len(self.arenas),   # runs so far
                       "defaults_validation": float(f.mean()),
                       "defaults_validation_per_arena": self.per_arena(f)[0].tolist(),
                       "best": {"z": self.z0.tolist(), "validation": float(f.mean()), "generation": -1}}

    def per_arena(self, f):
        """(points, arenas) means of (points, arenas * seeds) objectives, arena by arena."""
        f = np.asarray(f, np.float64)
        return f.reshape(len(f), len(self.arenas), -1).mean(2)

    def admissible(self, f, record):
        """Whether a point with validation objectives ``f`` may become the best (``best_rule``)."""
        return self.spec["best_rule"] == "pooled" or bool(
            np.all(self.per_arena(f)[0] <= np.asarray(record["defaults_validation_per_arena"])))

    def generation(self, g, state, record):
        """One generation: ask, evaluate on the generation's seeds, tell, re-evaluate its best."""
        s = self.spec
        k_ask, k_tell = jax.random.split(jax.random.fold_in(jax.random.key(s["seed"]), g))
        pop, state = self.es.ask(k_ask, state, self.es_params)
        pop = np.asarray(pop, np.float32)
        seeds = self.training_seeds(g)
        if s["best_rule"] == "pooled":
            f = self.evaluate(pop, seeds).mean(1)
            ok, excess = np.ones(len(pop), bool), np.zeros(len(pop))
        else:   # the defaults run beside the candidates, so each arena's comparison shares its seeds
            fa = self.evaluate(list(pop) + [self.z0], seeds)
            f = fa[:-1].mean(1)
            per = self.per_arena(fa)
            excess = np.maximum(per[:-1] - per[-1], 0).sum(1)   # worse than the defaults, summed over arenas
            ok = excess == 0
            record["evaluations"] += len(seeds) * len(self.arenas)
        # Deb's feasibility rule (Deb 2000, Comput. Methods Appl. Mech. Eng. 186): under
        # every_arena the strategy ranks the candidates no worse than the defaults on each arena
        # by their pooled mean, ahead of all others, and those by how much worse they are.
        fit = np.where(ok, f, f.max() + excess)
        state, _ = self.es.tell(k_tell, jnp.asarray(pop), jnp.asarray(fit, jnp.float32), state, self.es_params)
        i = int(np.argmin(np.where(ok, f, np.inf))) if ok.any() else int(np.argmin(f))
        fv = self.evaluate([pop[i]], self.validation_seeds())
        val = float(fv.mean())
        if val < record["best"]["validation"] and self.admissible(fv, record):
            record["best"] = {"z": pop[i].tolist(), "validation": val, "generation": g}
        mean = self.last_point(state, record)
        record["evaluations"] += (len(pop) * s["seeds"] + s["validation_seeds"]) * len(self.arenas)
        record["history"].append({
            "generation": g, "evaluations": record["evaluations"], "mean_objective": float(f.mean()),
            "best_objective": float(f[i]), "generation_best_validation": val,
            "best_validation": record["best"]["validation"],
            **{f"best_{k}": v for k, v in self.to_params(record["best"]["z"]).items()},
            **{f"mean_{k}": v for k, v in self.to_params(mean).items()}})
        record["generations_done"] = g + 1
        return state, record

    def last_point(self, state, record):
        """Where the strategy stands: its mean (random search has none: the best so far)."""
        mean = np.asarray(getattr(state, "mean", np.full(len(self.names), np.nan)), np.float32)
        return mean if np.all(np.isfinite(mean)) else np.asarray(record["best"]["z"], np.float32)

    def run(self, progress=True, checkpoint=None, log=None):
        """Every generation (resuming from ``checkpoint``, a folder, where it holds some);
        returns (state, record)."""
        store = Checkpoint(checkpoint, self) if checkpoint else None
        state, record = store.resume() if store else (None, None)
        if state is None:
            state, record = self.fresh()
        todo = range(record["generations_done"], self.spec["generations"])
        bar = tqdm(todo, desc=f"tune {self.spec['strategy']}", unit="gen", disable=not progress,
                   initial=record["generations_done"], total=self.spec["generations"])
        for g in bar:
            state, record = self.generation(g, state, record)
            if store:
                store.save(state, record)
            if log:
                log(record["history"][-1])
            bar.set_postfix(best=f"{record['best']['validation']:.4f}")
        return state, record

    def heldout(self, points: dict, finals=None):
        """Each labelled point on the held-out seeds (of every arena): objectives, paths found,
        median Euclidean ratio, and with several arenas the same per arena.  Where ``finals`` is a
        dict, it receives each label's final occupancies, one (seeds, H, W) bool array per arena."""
        n = self.spec["heldout_seeds"]
        seeds = list(range(HELDOUT0, HELDOUT0 + n))
        optima = [ArenaOptimum(a) for a in self.arenas]

        def summary(f, rows):
            ratios = [r["length_ratio"] for r in rows if r.get("length_ratio") is not None]
            return {"objective": np.asarray(f, float).tolist(), "objective_mean": float(np.mean(f)),
                    "path_found_fraction": float(np.mean([bool(r["path_found"]) for r in rows])),
                    "median_length_ratio": float(np.median(ratios)) if ratios else None}
        out = {}
        for label, z in points.items():
            d = self.to_params(z)
            f, results = self.objective([d] * n, seeds, frames=True)
            rows = [seed_metrics(res, opt) for res, opt in zip(results, optima)]
            out[label] = {"params": d, **summary(f, [r for rs in rows for r in rs])}
            if len(self.arenas) > 1:
                out[label]["per_arena"] = [{"arena": file, **summary(f[i * n:(i + 1) * n], rs)}
                                           for i, (file, rs) in enumerate(zip(self.files, rows))]
            if finals is not None:
                finals[label] = [np.asarray(res.state.occ).astype(bool) for res in results]
        return out


def _cmd(args):
    check_out(args.out)
    spec = load_tune_spec(args.spec)
    tuner = Tuner(spec)
    out = Path(args.out)
    with OutputLock(out):
        if getattr(args, "restart", False):
            discard(out)
        state, record = tuner.run(progress=not args.quiet, checkpoint=out / "checkpoint")
        points = {"defaults": tuner.z0, "best": np.asarray(record["best"]["z"], np.float32),
                  "last": tuner.last_point(state, record)}
        held = tuner.heldout(points)
        cmp = compare(held)
        d = cmp["best_minus_defaults"]
        beats = bool(np.isfinite(d["hi"]) and d["hi"] < 0)
        recommended = "best" if beats else "defaults"
        result = {"spec": spec, "strategy": spec["strategy"], "history": record["history"],
                  "defaults_validation": record["defaults_validation"], "best": record["best"],
                  "heldout": held, "comparison": cmp,
                  "recommendation": {"from": recommended, "params": held[recommended]["params"],
                                     "beats_defaults": beats}}
        write_generations(out / "generations.csv", record["history"])
        write_json(out / "tune.json", result)
    print(json.dumps({"recommendation": result["recommendation"], "best_minus_defaults": d}))
    if not beats:
        print(f"physarum-jax: tuned parameters do not beat the defaults on {spec['heldout_seeds']} held-out "
              f"seeds (paired difference {d['mean']:+.4f}, {100 * d['level']:.0f} % interval [{d['lo']:+.4f}, "
              f"{d['hi']:+.4f}]); recommending the defaults {held['defaults']['params']}", file=sys.stderr)
    print(f"wrote {out}/tune.json, generations.csv")
