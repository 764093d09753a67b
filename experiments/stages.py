"""Where a step's time goes: each stage of ``step`` timed alone, on the benchmark's arenas.

    python experiments/stages.py [--cases a,c] [--warm 200] [--repeats 30] [--out FILE.json]
    python experiments/stages.py --motor-against OTHER/physarum_jax/model/motion.py [--cases a,c] [--repeats 60]
    python experiments/stages.py --step-against population=OTHER/physarum_jax/model/population.py [--cases a,c]

Case (a): one run, 416x416, 70,000 agents; case (b): one run, 200x200, 24,000 agents (what
each CPU device runs in turn in a batch as run_batch runs it); case (c): a vmapped batch of 8
on 200x200 with 24,000 agents each (physarum_jax.studies.benchmark's arenas).  The state is taken after ``--warm``
steps of the real model, so the blob is as the benchmark's repeats see it.  Each stage is then
jitted on its own, with the inputs the step gives it at that state, and timed as the minimum
over ``--repeats`` calls (each call blocks until done): project, motor (its claim rounds
included; ``motor_first_round`` is the same stage with the first claim round alone), deposit,
sense, diffuse, division (a division step) and removal (a removal step).  The per-step cost
weighs division by 1/``division_interval`` and removal by 1/``removal_interval``; ``step`` is
the whole step, jitted as the model runs it, timed on each kind of step (with or without each
test) and weighted by how often each kind falls.  Stages timed alone lose the fusions XLA
makes across them, so their sum need not equal the step.  One XLA device (the batch of case
(c) is vmapped on it).

``--motor-against FILE`` times this checkout's motor stage against the ``motor_stage`` of
another version of ``motion.py`` (loaded beside it, with this package's other modules), the
two interleaved call by call in one process on the same state, so the machine's drift falls
on both alike; it also checks that the two give the same bits.  ``--step-against NAME=FILE``
does the same for the whole step, run as the model runs it (10-step blocks, so division
and removal fall as often as in a run), with the stage module ``physarum_jax.NAME`` that
step.py calls replaced by FILE in the other.
"""
from __future__ import annotations

import argparse
import functools
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from physarum_jax.model import field, motion, population, sensing
from physarum_jax.model.rng import draws
from physarum_jax.model.step import Model, fusion_boundary, see_through
from physarum_jax.runs.rollout import seed_keys
from physarum_jax.runs.sharding import stack_params, state_axes
from physarum_jax.studies.benchmark import bench_arena

CASES = {"a": (416, 70000, 1), "b": (200, 24000, 1), "c": (200, 24000, 8)}


def _time(f, args, repeats):
    jax.block_until_ready(f(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def stage_functions(model):
    """{name: f(state, key) -> output} for each stage, fed as ``step`` feeds it."""
    st, geom = model.static, model.geom

    def parts(state, key):
        p, s = state.params, state.t + 1
        return p, s, draws(key), fusion_boundary(s, st.fusion_boundaries)

    def project(state, key):
        p, s, d, own = parts(state, key)
        return field.project(state.trail, geom, state.occ, p, s, st.exposure_window, st.exposure_box,
                             st.exposure_unit, own)

    def motor(state, key, rounds=st.claim_rounds):
        p, s, d, own = parts(state, key)
        return motion.motor_stage(agents=state.agents, occ=state.occ, passable=geom.passable, step_size=p.step_size,
                                  draws=d, claim=st.claim, rounds=rounds, own=own)

    def deposit(state, key):
        return field.deposit(state.trail, state.occ, state.params.deposit)

    def sense(state, key):
        p, s, d, own = parts(state, key)
        return sensing.sensory_stage(trail=state.trail, agents=state.agents, params=p, draws=d, edge=st.edge, own=own,
                                     clear=see_through(geom, st.occluders), occlusion=st.occlusion_samples)

    def diffuse(state, key):
        p, s, d, own = parts(state, key)
        return field.diffuse(state.trail, p.damping, st.diffusion_window, st.edge, geom.absorbing,
                             p.wall_absorption, own)

    def divide(state, key):
        p, s, d, own = parts(state, key)
        return population.divide(agents=state.agents, next_id=state.next_id, occ=state.occ, passable=geom.passable,
                                 params=p, draws=d, window=st.adapt_window, claim=st.claim, own=own)

    def remove(state, key):
        p, s, d, own = parts(state, key)
        prio = population.priorities(d.removal, state.agents.ids) if st.removal == "sequential" else None
        return population.remove(state.agents.pos, state.agents.alive, state.occ, p, st.adapt_window, prio, own=own)

    return {"project": project, "motor": motor, "motor_first_round": functools.partial(motor, rounds=1),
            "deposit": deposit, "sense": sense, "diffuse": diffuse,
            "division": divide, "removal": remove}


def setup(case):
    """(model, state axes, initial batch State, run keys) of a benchmark case, seeds 0 .. B - 1."""
    size, agents, batch = CASES[case]
    model = Model.build(bench_arena(size, agents))
    params, axes = stack_params([model.params()] * batch)
    sax = state_axes(axes)
    init = jax.vmap(lambda k, q: model.init(k, q), in_axes=(0, axes), out_axes=sax)
    keys = jnp.stack([seed_keys(s)[0] for s in range(batch)])
    run_keys = jnp.stack([seed_keys(s)[1] for s in range(batch)])
    return model, sax, jax.jit(init)(keys, params), run_keys


def measure(case, warm, repeats):
    size, agents, batch = CASES[case]
    model, sax, state, run_keys = setup(case)
    p = model.params()
    step = jax.vmap(model.step, in_axes=(sax, 0), out_axes=sax)
    adv = jax.jit(
        lambda s, k: jax.lax.fori_loop(
            0, warm, lambda i, x: step(x, jax.vmap(jax.random.fold_in, (0, None))(k, x.t)), s
        )
    )
    state = adv(state, run_keys)
    alive = float(np.asarray(state.population).mean())
    key = jax.vmap(jax.random.fold_in, (0, None))(run_keys, state.t)
    out = {"case": case, "lattice": f"{size}x{size}", "agents": agents, "batch": batch, "warm_steps": warm,
           "alive_mean": alive, "capacity": model.static.capacity, "ms": {}}
    for name, f in stage_functions(model).items():
        g = jax.jit(jax.vmap(f, in_axes=(sax, 0)))
        out["ms"][name] = _time(g, (state, key), repeats)
    # The whole step on each kind of step (division test or not, removal test or not), weighted
    # by how often each kind falls in a period of lcm(division, removal interval) steps.
    whole = jax.jit(step)
    div_i, rem_i = int(p.division_interval), int(p.removal_interval)
    period = np.lcm(div_i, rem_i)
    kinds = {}
    for t in range(1, period + 1):
        kinds.setdefault((t % div_i == 0, t % rem_i == 0), []).append(t)
    step_ms = 0.0
    for (d, r), ts in kinds.items():
        label = "step" + ("_division" if d else "") + ("_removal" if r else "") + ("" if d or r else "_plain")
        t0 = int(state.t) - int(state.t) % period + ts[0] - 1   # state.t + 1 falls on this kind
        ms = _time(whole, (state.replace(t=jnp.int32(t0)), key), repeats)
        out["ms"][label] = ms
        step_ms += ms * len(ts) / period
    ms = out["ms"]
    out["per_step_ms"] = {k: ms[k] for k in ("project", "motor", "motor_first_round", "deposit", "sense", "diffuse")}
    out["per_step_ms"]["division"] = ms["division"] / div_i
    out["per_step_ms"]["removal"] = ms["removal"] / rem_i
    out["per_step_ms"]["step"] = step_ms
    return out


def _load(name, path):
    """``path`` (another version of one of this package's modules) loaded beside it, with this
    package's other modules."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"physarum_jax.model._{name}_other", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _interleaved(fs, args, repeats, per=1):
    """Whether the compiled ``fs`` ({"this", "other"}) give the same bits on ``args``, and each
    one's ms per call (divided by ``per``), the two called in turn ``repeats`` times."""
    outs = {k: jax.tree_util.tree_leaves(jax.block_until_ready(f(*args))) for k, f in fs.items()}
    same = all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(outs["this"], outs["other"]))
    ms = {k: [] for k in fs}
    for _ in range(repeats):
        for k, f in fs.items():
            t = time.perf_counter()
            jax.block_until_ready(f(*args))
            ms[k].append((time.perf_counter() - t) * 1e3 / per)
    return same, {k: {"min": min(v), "median": float(np.median(v))} for k, v in ms.items()}


def motor_against(case, other, warm, repeats):
    """This checkout's motor stage against ``other`` (a motion.py), interleaved (see above)."""
    theirs = _load("motion", other)
    model, sax, state, run_keys = setup(case)
    st, geom = model.static, model.geom
    step = jax.vmap(model.step, in_axes=(sax, 0), out_axes=sax)
    fold = jax.vmap(jax.random.fold_in, (0, None))
    state = jax.jit(lambda s, k: jax.lax.fori_loop(0, warm, lambda i, x: step(x, fold(k, x.t)), s))(state, run_keys)
    key = fold(run_keys, state.t)

    def stage(mod):
        def f(state, key):
            return mod.motor_stage(agents=state.agents, occ=state.occ, passable=geom.passable,
                                   step_size=state.params.step_size, draws=draws(key), claim=st.claim,
                                   rounds=st.claim_rounds, own=fusion_boundary(state.t + 1, st.fusion_boundaries))
        return jax.jit(jax.vmap(f, in_axes=(sax, 0)))

    same, ms = _interleaved({"this": stage(motion), "other": stage(theirs)}, (state, key), repeats)
    return {"case": case, "other": str(other), "alive_mean": float(np.asarray(state.population).mean()),
            "identical": same, "warm_steps": warm, "repeats": repeats, **{f"motor_ms_{k}": v for k, v in ms.items()}}


def step_against(case, name, other, warm, repeats):
    """This checkout's whole step against one whose stage module ``name`` is ``other``."""
    from physarum_jax.model import step as step_module
    from physarum_jax.runs.rollout import make_advance
    theirs = _load(name, other)
    model, sax, state, run_keys = setup(case)
    ours = getattr(step_module, name)
    advance = {}
    for label, mod in (("this", ours), ("other", theirs)):
        setattr(step_module, name, mod)   # step.py looks its stages up when it is traced
        try:
            f = make_advance(step_module.make_step(model.static, model.geom), 10, 5, frames=False, state_axes=sax)
            advance[label] = jax.jit(f).lower(state, run_keys).compile()
        finally:
            setattr(step_module, name, ours)
    for _ in range(-(-warm // 50)):
        state = advance["this"](state, run_keys)[0]
    same, ms = _interleaved(advance, (state, run_keys), repeats, per=50)
    return {
        "case": case,
        "module": name,
        "other": str(other),
        "alive_mean": float(np.asarray(state.population).mean()),
        "identical": same,
        "warm_steps": int(state.t),
        "repeats": repeats,
        **{f"step_ms_{k}": v for k, v in ms.items()},
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default="a,c")
    ap.add_argument("--warm", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--out")
    ap.add_argument("--motor-against", metavar="FILE", help="another version's motion.py (see above)")
    ap.add_argument("--step-against", metavar="NAME=FILE", help="another version of a stage module (see above)")
    args = ap.parse_args(argv)
    from physarum_jax.runs.manifest import environment
    env = environment()
    rows = []
    for case in args.cases.split(","):
        if args.motor_against or args.step_against:
            if args.step_against:
                name, _, other = args.step_against.partition("=")
                row = step_against(case, name, other, args.warm, args.repeats)
            else:
                row = motor_against(case, args.motor_against, args.warm, args.repeats)
            row.update(commit=env["git_commit"], jax=env["versions"]["jax"], cpu=env["cpu"], cores=env["cores"],
                       date=time.strftime("%Y-%m-%d", time.gmtime()))
            rows.append(row)
            print(json.dumps(row), flush=True)
            continue
        row = measure(case, args.warm, args.repeats)
        row.update(commit=env["git_commit"], jax=env["versions"]["jax"], cpu=env["cpu"], cores=env["cores"],
                   date=time.strftime("%Y-%m-%d", time.gmtime()))
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("case", "alive_mean", "per_step_ms")}), flush=True)
    if args.out:
        from physarum_jax.io import write_json
        write_json(args.out, rows)
    return rows


if __name__ == "__main__":
    main()
