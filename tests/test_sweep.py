"""Sweeps: spec validation, tidy output, resume, and identical results on 4 forced CPU devices."""
import os
from pathlib import Path
import subprocess
import sys

import pytest

from physarum_jax.errors import InputError
from physarum_jax.studies.sweep import load_spec, parameter_sets, read_results, run_sweep
from physarum_jax.testing import tiny_room

SPEC = """
arena = "tiny.png"
steps = 150
every = 50
seeds = 2
[grid]
sensor_offset = [5.0, 7.0]
[random]
n = 2
seed = 1
ranges = { damping = [0.85, 0.95] }
"""


@pytest.fixture(scope="module")
def spec_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    tiny_room(d, population=600, name="tiny")
    (d / "spec.toml").write_text(SPEC)
    return d


def test_parameter_sets(spec_dir):
    pts = parameter_sets(load_spec(spec_dir / "spec.toml"))
    assert len(pts) == 4 and {p["sensor_offset"] for p in pts} == {5.0, 7.0}
    assert all(0.85 <= p["damping"] <= 0.95 for p in pts)


@pytest.mark.parametrize("body, msg", [
    ("arena = 'tiny.png'\nsteps = 10\nbogus = 1\n", "unknown key 'bogus'"),
    ("steps = 10\n", "missing 'arena'"),
    ("arena = 'nope.png'\nsteps = 10\n", "arena 'nope.png' not found"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 3\n", "must divide steps"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[grid]\nsensr = [1.0]\n", "unknown parameter 'sensr'"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[grid]\ndamping = [2.0]\n", "out of range"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[random]\nn = 2\nranges = { damping = [0.9, 0.8] }\n", "lo <= hi"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nseeds = -1\n", "must be >= 1, got -1 at seeds"),
    ("arena = 5\nsteps = 10\n", "must be a string, got 5 at arena"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nmemory_gb = inf\n", "must be finite.*memory_gb"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nmemory_gb = true\n", "must be a number.*memory_gb"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nparams = [1, 2]\n", r"must be a table.*\[params\]"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\ngrid = 'x'\n", r"must be a table.*\[grid\]"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nseeds = [true]\n", "must be an integer, got True at seeds"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\nseeds = []\n", "must not be empty"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[random]\nn = 2\nseed = 'x'\nranges = { damping = [0.8, 0.9] }\n",
     r"must be an integer.*\[random\].seed"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[random]\nn = 2\nseed = -1\nranges = { damping = [0.8, 0.9] }\n",
     r"must be >= 0.*\[random\].seed"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[random]\nn = 2\nseed = 1.5\nranges = { damping = [0.8, 0.9] }\n",
     r"must be an integer.*\[random\].seed"),
    ("arena = 'tiny.png'\nsteps = 10\nevery = 5\n[random]\nn = 2\nranges = 'x'\n", r"must be a table.*ranges"),
])
def test_spec_errors(spec_dir, body, msg):
    (spec_dir / "bad.toml").write_text(body)
    with pytest.raises(InputError, match=msg) as e:
        load_spec(spec_dir / "bad.toml")
    assert "bad.toml" in str(e.value)


def test_sweep_table_and_resume(spec_dir, tmp_path, monkeypatch):
    full = run_sweep(spec_dir / "spec.toml", tmp_path / "a", progress=False, chunk=2)
    cols = read_results(full)
    assert len(cols["seed"]) == 8 and set(cols["sensor_offset"]) == {5.0, 7.0}
    for k in ("path_found", "length_ratio", "n_loops", "readout_step", "damping"):
        assert k in cols
    assert (tmp_path / "a" / "manifest.json").exists()
    # interrupt after two chunks, then resume: identical table
    import physarum_jax.studies.sweep as sw
    real = sw.write_text
    count = {"n": 0}

    def failing(path, text):
        real(path, text)
        count["n"] += 1
        if count["n"] == 2:
            raise KeyboardInterrupt
    monkeypatch.setattr(sw, "write_text", failing)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec_dir / "spec.toml", tmp_path / "b", progress=False, chunk=2)
    monkeypatch.setattr(sw, "write_text", real)
    assert len(list((tmp_path / "b" / "chunks").glob("*.csv"))) == 2
    again = run_sweep(spec_dir / "spec.toml", tmp_path / "b", progress=False, chunk=2)
    assert Path(again).read_text() == Path(full).read_text()
    with pytest.raises(InputError, match="holds a different sweep"):
        run_sweep(spec_dir / "spec.toml", tmp_path / "b", progress=False, chunk=4)


@pytest.mark.slow
def test_four_devices_identical_to_one(spec_dir, tmp_path):
    one = run_sweep(spec_dir / "spec.toml", tmp_path / "one", progress=False, chunk=4, n_devices=1)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    code = ("import jax, sys; from physarum_jax.studies.sweep import run_sweep; assert jax.device_count() == 4; "
            f"run_sweep({str(spec_dir / 'spec.toml')!r}, {str(tmp_path / 'four')!r}, progress=False, chunk=4)")
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    man = (tmp_path / "four" / "manifest.json").read_text()
    assert '"device_count": 4' in man
    assert (tmp_path / "four" / "results.csv").read_text() == Path(one).read_text()


@pytest.mark.parametrize("content, msg", [
    (b"", "empty results table"), (b"a,b\n1\n", "row has 1 fields, the header 2 at line 2"),
    (bytes(range(256)), "cannot read a results table"), (b"a,b\n1,2\n", "no 'seed' column")])
def test_study_refuses_a_bad_table_in_one_line(tmp_path, capsys, content, msg):
    from physarum_jax.cli.main import main
    (tmp_path / "r.csv").write_bytes(content)
    assert main(["study", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and "r.csv" in err[0]



@pytest.mark.slow
def test_two_processes_identical_to_one(spec_dir, tmp_path):
    # jax.distributed on loopback: two processes of one CPU device each run one sweep over the
    # global mesh; every process writes its own (whole) table, byte-identical to one process.
    import json
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, JAX_PLATFORMS="cpu", PHYSARUM_JAX_CACHE="off")
    one = tmp_path / "one"
    subprocess.run([sys.executable, "-m", "physarum_jax.cli", "--host-devices", "1", "sweep",
                    str(spec_dir / "spec.toml"), "--out", str(one)], check=True, env=env, capture_output=True)
    procs = [subprocess.Popen([sys.executable, "-m", "physarum_jax.cli", "sweep", str(spec_dir / "spec.toml"),
                               "--out", str(tmp_path / f"p{k}"), "--host-devices", "1",
                               "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(k)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in (0, 1)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    for k in (0, 1):
        man = json.loads((tmp_path / f"p{k}" / "manifest.json").read_text())
        assert man["process_count"] == 2 and man["process_index"] == k and man["device_count"] == 2
        assert (tmp_path / f"p{k}" / "results.csv").read_text() == (one / "results.csv").read_text()
