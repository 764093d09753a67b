"""Parameter sweeps: a TOML spec -> one compiled, vmapped (and sharded) program per chunk.

Spec (all paths relative to the spec file)::

    arena = "../arenas/fig1.png"
    steps = 3000
    every = 100            # snapshot interval (readout rule, convergence)
    seeds = 4              # or an explicit list [0, 1, 5]
    memory_gb = 4.0        # chunk size is chosen to fit this budget
    [params]               # fixed overrides
    damping = 0.9
    [grid]                 # every combination
    sensor_offset = [5.0, 7.0, 9.0]
    [random]               # and/or n random points, uniform in each range
    n = 8
    seed = 0
    ranges = { rotation_angle = [30.0, 60.0] }

Output in DIR: ``results.csv`` (one row per parameter set x seed: the swept parameters,
``seed`` and every path metric), ``chunks/`` (each finished chunk, so an interrupted sweep
resumes where it stopped with identical results) and ``manifest.json``.
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from ..digest import file_sha256
from ..errors import InputError
from ..io import make_folder, read_toml, write_json, write_text
from ..model.arena import load_arena
from ..model.params import INT_PARAMS, NEVER, check_param_overrides, params_to_dict
from ..model.step import Model
from ..runs.batch import group_size_for, run_batch
from ..runs.manifest import environment, input_digests
from ..spec import OPTIONAL, REQUIRED, check, resolve_file, validate
from ..stats.metrics import ArenaOptimum
from ..stats.report import json_safe, seed_metrics

# key: (kind for spec.check, lo, hi, default); seeds (a count or a list) are checked in load_spec.
SPEC_SCHEMA = {"arena": ("str", None, None, REQUIRED), "steps": ("int", 1, NEVER, REQUIRED),
               "every": ("int", 1, NEVER, 100), "seeds": (None, None, None, 1),
               "memory_gb": ("float", 1e-3, 1e6, 4.0), "params": ("table", None, None, {}),
               "grid": ("table", None, None, {}), "random": ("table", None, None, OPTIONAL),
               "population": ("int", 1, 10 ** 8, OPTIONAL)}
RANDOM_SCHEMA = {"n": ("int", 1, 10 ** 6, REQUIRED), "seed": ("int", 0, 2 ** 63 - 1, 0),
                 "ranges": ("table", None, None, REQUIRED)}
METRIC_KEYS = ("final_population", "overflow", "connected", "width", "spread", "path_found", "single_path",
               "n_loops", "path_length",
               "optimal_length", "length_ratio", "hausdorff", "band_width", "clearance_min", "clearance_mean",
               "octile_ratio", "path_spread", "blob_area", "single_path_step", "converged_step", "readout_step",
               "readout_path_found", "readout_single_path", "readout_n_loops", "readout_path_length",
               "readout_length_ratio", "readout_hausdorff", "readout_band_width", "readout_clearance_min",
               "readout_clearance_mean")


def load_spec(path) -> dict:
    """Parse and validate a sweep spec; every problem is reported before any work starts."""
    path = Path(path)
    spec = validate(path, read_toml(path, "sweep spec"), SPEC_SCHEMA)
    spec["arena"] = resolve_file(path, spec["arena"], "arena")
    if spec["steps"] % spec["every"]:
        raise InputError(path, f"every ({spec['every']}) must divide steps ({spec['steps']})", "every")
    seeds = spec["seeds"]
    if isinstance(seeds, list):
        seeds = [check(path, s, "int", "seeds", 0, 2**31 - 1) for s in seeds]
        if not seeds:
            raise InputError(path, "seeds must not be empty", "seeds")
    else:
        seeds = list(range(check(path, seeds, "int", "seeds", 1, 2**31 - 1)))
    spec["seeds"] = seeds
    check_param_overrides(path, spec["params"], "[params]")
    grid = spec["grid"]
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise InputError(path, f"grid values for {k!r} must be a non-empty list", f"[grid].{k}")
        for v in vals:
            check_param_overrides(path, {k: v}, f"[grid].{k}")
    rnd = spec.get("random")
    if rnd is not None:
        rnd = spec["random"] = validate(path, rnd, RANDOM_SCHEMA, "[random].")
        ranges = rnd["ranges"]
        if not ranges:
            raise InputError(path, "[random] needs ranges = { name = [lo, hi] }", "[random].ranges")
        for k, r in ranges.items():
            if k in INT_PARAMS:
                raise InputError(path, f"{k} is an integer parameter; sweep it with [grid]", f"[random].ranges.{k}")
            if not (
                isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) for x in r) and r[0] <= r[1]
            ):
                raise InputError(
                    path, f"range for {k!r} must be [lo, hi] with lo <= hi, got {r!r}", f"[random].ranges.{k}"
                )
            for x in r:
                check_param_overrides(path, {k: x}, f"[random].ranges.{k}")
        overlap = set(ranges) & set(grid)
        if overlap:
            raise InputError(path, f"{sorted(overlap)[0]!r} is both in [grid] and [random]")
    spec["_path"] = str(path)
    return spec


def parameter_sets(spec) -> list[dict]:
    """Every swept point as {name: value} (grid x random)."""
    grid = spec.get("grid", {})
    points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())] if grid else [{}]
    rnd = spec.get("random")
    if rnd:
        rng = np.random.default_rng(rnd.get("seed", 0))
        draws = [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in rnd["ranges"].items()} for _ in range(rnd["n"])]
        points = [{**p, **d} for p in points for d in draws]
    return points


def run_bytes(static, n_snaps) -> int:
    """Rough device memory of one run: state, snapshot frames, and working buffers."""
    cells = static.height * static.width
    return int(cells * (n_snaps + 40) + static.capacity * 80)


def manifest(spec, model, n_rows, chunk):
    sidecar = model.arena.sidecar
    return {"spec": {k: v for k, v in spec.items() if not k.startswith("_")}, **environment(),
            "inputs": input_digests([spec.get("_path"), spec["arena"], sidecar]),
            "arena_sha256": file_sha256(spec["arena"]), "base_params": spec.get("params", {}),
            "resolved_base_params": params_to_dict(model.params(spec.get("params", {}))),
            "swept": sorted(set(spec.get("grid", {})) | set((spec.get("random") or {}).get("ranges", {}))),
            "seeds": spec["seeds"], "steps": spec["steps"], "rows": n_rows, "chunk_size": chunk,
            "backend": jax.default_backend(), "device_count": jax.device_count(),
            "static": repr(model.static)}


def _spec_hash(spec):
    keep = {k: v for k, v in spec.items() if k not in ("_path", "memory_gb")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def run_sweep(spec_path, out, progress=True, n_devices=None, chunk=None) -> Path:
    """Run (or resume) a sweep; returns the path of ``results.csv``."""

    spec = load_spec(spec_path)
    out = Path(out)
    arena = load_arena(spec["arena"], population=spec.get("population"))
    model = Model.build(arena)
    if arena.n_sources < 2:
        raise InputError(spec["arena"], "a sweep measures a two-source path; the arena has one source")
    points = parameter_sets(spec)
    swept = sorted({k for p in points for k in p})
    rows = [(i, p, s) for i, p in enumerate(points) for s in spec["seeds"]]
    ndev = n_devices or jax.device_count()
    n_snaps = spec["steps"] // spec["every"] + 1
    if chunk is None:
        fit = max(1, int(spec["memory_gb"] * 2**30 // run_bytes(model.static, n_snaps)))
        chunk = min(len(rows), fit)
    chunk = max(ndev, (chunk // ndev) * ndev)
    man = manifest(spec, model, len(rows), chunk)
    man["spec_hash"] = _spec_hash(spec)
    chunks_dir = out / "chunks"
    old = out / "manifest.json"
    if old.exists():
        prev = json.loads(old.read_text())
        if prev.get("spec_hash") != man["spec_hash"] or prev.get("chunk_size") != chunk:
            raise InputError(out, "holds a different sweep (spec or chunk size changed); use a new --out directory")
    make_folder(chunks_dir)
    write_json(old, man)
    opt = ArenaOptimum(arena)
    n_chunks = math.ceil(len(rows) / chunk)
    bar = None
    if progress:
        bar = tqdm(total=n_chunks, desc="sweep", unit="chunk")
    header = swept + ["seed"] + list(METRIC_KEYS)
    for c in range(n_chunks):
        f = chunks_dir / f"chunk_{c:05d}.csv"
        if f.exists():
            if bar:
                bar.update(1)
            continue
        part = rows[c * chunk:(c + 1) * chunk]
        # One compiled batch size for every chunk: pad to a whole group (run_batch makes a chunk
        # in groups of one run per device on several CPU devices, else all at once).
        group = group_size_for(chunk, ndev, jax.devices()[0].platform)
        pad = part + [part[-1]] * (-len(part) % group)
        plist = [model.params({**spec.get("params", {}), **p}) for _, p, _ in pad]
        res = run_batch(model, plist, [s for _, _, s in pad], spec["steps"], spec["every"],
                        chunk_steps=spec["steps"], n_devices=ndev)
        metrics = seed_metrics(res, opt, (0, 1), network=False)[:len(part)]
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        for (_, p, s), m in zip(part, json_safe(metrics)):
            w.writerow([p.get(k, "") for k in swept] + [s] + [_cell(m.get(k)) for k in METRIC_KEYS])
        write_text(f, buf.getvalue())
        if bar:
            bar.update(1)
    if bar:
        bar.close()
    lines = []
    for c in range(n_chunks):
        body = (chunks_dir / f"chunk_{c:05d}.csv").read_text().splitlines()
        lines.extend(body if c == 0 else body[1:])
    result = out / "results.csv"
    write_text(result, "\n".join(lines) + "\n")
    return result


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    return v


def read_results(path):
    """results.csv -> dict of column name -> numpy array (empty cells are NaN)."""
    try:
        with open(path, newline="") as f:
            r = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(path, f"cannot read a results table ({e.__class__.__name__}: {e})") from None
    if not r or not r[0]:
        raise InputError(path, "empty results table: expected a header row and one row per run")
    head, body = r[0], r[1:]
    for i, row in enumerate(body, 2):
        if len(row) != len(head):
            raise InputError(path, f"row has {len(row)} fields, the header {len(head)}", f"line {i}")
    cols = {}
    for j, h in enumerate(head):
        vals = [row[j] for row in body]
        try:
            cols[h] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            cols[h] = np.array(vals)
    return cols


def _cmd(args):
    print(run_sweep(args.spec, args.out, not args.quiet, chunk=args.chunk))
