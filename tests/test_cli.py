"""The command line end to end, and its one-line error messages."""
import json
from pathlib import Path

import pytest

from physarum_jax.cli.main import main
from physarum_jax.testing import tiny_room

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def tiny_png(tmp_path_factory):
    d = tmp_path_factory.mktemp("arena")
    tiny_room(d, population=700, name="tiny")
    return d / "tiny.png"


def test_run_writes_outputs_and_metrics(tiny_png, tmp_path, capsys):
    out = tmp_path / "out"
    assert (
        main(["run", str(tiny_png), "--steps", "200", "--seeds", "2", "--every", "50", "--out", str(out), "--quiet"])
        == 0
    )
    for f in ("final.png", "montage.png", "run.gif", "metrics.json"):
        assert (out / f).stat().st_size > 0
    rows = json.loads((out / "metrics.json").read_text())
    assert [r["seed"] for r in rows] == [0, 1]
    for r in rows:
        for key in ("final_population", "path_found", "path_length", "optimal_length", "length_ratio",
                    "hausdorff", "band_width", "clearance_min", "clearance_mean", "n_loops",
                    "converged_step", "single_path_step", "readout_step", "readout_length_ratio"):
            assert key in r
        assert r["final_population"] <= 700 and r["optimal_length"] > 0
    # rerunning the same command resumes from the finished checkpoint and gives the same metrics
    assert (
        main(["run", str(tiny_png), "--steps", "200", "--seeds", "2", "--every", "50", "--out", str(out), "--quiet"])
        == 0
    )
    assert json.loads((out / "metrics.json").read_text()) == rows


@pytest.mark.parametrize("args, msg", [
    (["--param", "dampng=0.5"], "unknown parameter 'dampng'"),
    (["--param", "damping=2"], "damping=2.0 out of range"),
    (["--param", "damping"], "expected NAME=VALUE"),
    (["--steps", "0"], "--steps: must be >= 1"),
    (["--every", "7"], "does not divide"),
    (["--population", "100000"], "population 100000 out of range"),
])
def test_run_bad_arguments(tiny_png, tmp_path, capsys, args, msg):
    rc = main(["run", str(tiny_png), "--steps", "100", "--out", str(tmp_path / "o"), "--quiet"] + args)
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and "Traceback" not in err and err.count("\n") == 1


def test_run_missing_arena(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.png"), "--out", str(tmp_path)]) == 2
    assert "nope.png: no such file" in capsys.readouterr().err


def test_optimum_scen_and_points(capsys):
    assert main(["optimum", str(DATA / "arena.map"), "--scen", str(DATA / "arena.map.scen")]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 40 and all(r["euclidean"] <= r["octile"] + 1e-9 for r in rows)
    assert main(["optimum", str(DATA / "arena.map"), "--start", "1,11", "--goal", "1,12"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["octile"] == 1.0
    assert main(["optimum", str(DATA / "arena.map"), "--start", "0,0", "--goal", "1,12"]) == 2
    assert "not a free cell" in capsys.readouterr().err


def test_run_on_moving_ai_map(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["run", str(DATA / "arena.map"), "--start", "5,25", "--goal", "40,25", "--steps", "100",
                 "--every", "50", "--seeds", "1", "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "metrics.json").read_text())[0]["optimal_length"] > 30


@pytest.mark.parametrize("args, msg", [
    (["run", "{png}", "--out", "{out}", "--param", "division_interval=inf"], "must be finite"),
    (["run", "{png}", "--out", "{out}", "--param", "removal_interval=nan"], "must be finite"),
    (["run", "{png}", "--out", "{out}", "--every", "-5"], "--every"),
    (["run", "{png}", "--out", "{out}", "--chunk", "0"], "--chunk"),
    (["run", "{png}", "--out", "{out}", "--seed0", "18446744073709551616"], "--seed0"),
    (["run", "{png}", "--out", ""], "empty string"),
    (["run", "{png}", "--out", "{file}"], "not a folder"),
    (["run", "{png}", "--out", "{file}/sub"], "not a folder"),
    (["run", "{png}", "--out", "/proc/x", "--steps", "10"], "/proc"),   # a virtual file system (even for root)
    (["run", "{png}", "--out", "/sys/x", "--steps", "10"], "/sys"),
    (["run", "{png}", "--steps", "x", "--out", "{out}"], "invalid int value"),
    (["run", "{png}", "--bogus", "--out", "{out}"], "unrecognized arguments"),
    (["run", "{png}", "--occlusion", "65", "--out", "{out}"], "--occlusion: must be 0..64"),
    (["run", "{png}", "--occlusion", "7", "--engine", "sequential", "--out", "{out}"], "see through walls"),
    (["plan", str(DATA / "arena.map"), "--start", "1,11", "--goal", "44,25", "--occlusion", "-1", "--out", "{out}"],
     "--occlusion"),
    (["optimum", str(DATA / "arena.map"), "--start", "1,11"], "give both"),
    (["run", str(DATA / "arena.map"), "--start", "nan,1", "--goal", "44,25", "--out", "{out}"], "expected finite X,Y"),
    (["run", str(DATA / "arena.map"), "--start", "1.5,11", "--goal", "44,25", "--out", "{out}"], "X,Y integers"),
    (["optimum", str(DATA / "arena.map"), "--start", "-1,0", "--goal", "3,3"], "not a free cell"),
    (["reproduce", "fig1", "--seeds", "0", "--out", "{out}"], "--seeds"),
    (["reproduce", "fig1", "--seeds", "18446744073709551616", "--out", "{out}"], "beyond the 32-bit integer range"),
    (["run", "{png}", "--seeds", "2000000000", "--out", "{out}"], "at most 100000"),
    (["--host-devices", "0", "run", "{png}", "--out", "{out}"], "--host-devices"),
    (["run", "{png}", "--out", "{out}", "--coordinator", "127.0.0.1:1234"], "need --coordinator, --num-processes"),
    (["--coordinator", "nowhere", "--num-processes", "2", "--process-id", "0", "run", "{png}", "--out", "{out}"],
     "expected HOST:PORT"),
    (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2", "run", "{png}", "--out", "{out}"],
     "expected an integer in 0..1"),
])
def test_bad_input_is_one_line_and_writes_nothing(tiny_png, tmp_path, capsys, args, msg):
    f = tmp_path / "a_file"
    f.write_text("x")
    out = tmp_path / "never"
    args = [a.format(png=tiny_png, out=out, file=f) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and "Traceback" not in err[0], err
    assert not out.exists()


def test_version_and_host_devices_after_the_subcommand(capsys, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "")   # restored after the test
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("physarum-jax ")
    from physarum_jax.cli.main import _host_devices
    monkeypatch.setenv("XLA_FLAGS", "")
    assert _host_devices(["optimum", "x.map", "--host-devices", "3", "--start", "-1,2"]) == \
        ["optimum", "x.map", "--start=-1,2"]
    import os
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=3"
    monkeypatch.setenv("XLA_FLAGS", "")
    _host_devices(["optimum", "x.map"])    # no flag: one device per core
    assert os.environ["XLA_FLAGS"] == f"--xla_force_host_platform_device_count={os.cpu_count()}"


@pytest.mark.slow
def test_resume_is_keyed_by_content_and_damage_is_one_line(tiny_png, tmp_path, capsys):
    """A moved wall in the same-named PNG is refused, naming what changed; a damaged
    checkpoint is one line pointing at --restart, which then starts again; a second writer
    into a locked folder is refused."""
    import shutil

    from PIL import Image
    import numpy as np

    from physarum_jax.io import OutputLock
    d = tmp_path / "arena"
    d.mkdir()
    png = d / "tiny.png"
    shutil.copy(tiny_png, png)
    shutil.copy(tiny_png.with_suffix(".toml"), d / "tiny.toml")
    out = tmp_path / "out"
    cmd = ["run", str(png), "--steps", "100", "--seeds", "1", "--every", "50", "--chunk", "50", "--out", str(out),
           "--quiet"]
    assert main(cmd) == 0
    g = np.asarray(Image.open(png)).copy()
    g[8:12, 20] = 100                       # a new piece of wall, same size and name
    Image.fromarray(g).save(png)
    capsys.readouterr()
    assert main(cmd) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "changed: geometry" in err[0]
    (out / "checkpoint" / "plan.json").write_text("{trunc")
    assert main(cmd) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plan.json" in err[0] and "--restart" in err[0]
    assert main(cmd + ["--restart"]) == 0
    (out / "checkpoint" / "state.npz").write_bytes(b"PK\x03\x04 truncated")
    capsys.readouterr()
    assert main(cmd) == 2
    assert "state.npz" in capsys.readouterr().err and main(cmd + ["--restart"]) == 0
    for damage in (b"garbage", None):     # a garbage and a missing snapshot file
        snap = out / "checkpoint" / "snaps_0001.npz"
        snap.write_bytes(damage) if damage else snap.unlink()
        capsys.readouterr()
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "snaps_0001.npz: missing or damaged snapshots" in err[0] and "--restart" in err[0]
        assert main(cmd + ["--restart"]) == 0
    with OutputLock(out):
        capsys.readouterr()
        assert main(cmd + ["--restart"]) == 2
        assert "another physarum-jax process" in capsys.readouterr().err


@pytest.mark.slow
def test_run_until_converged_stops_early(tiny_png, tmp_path):
    out = tmp_path / "c"
    assert main(["run", str(tiny_png), "--steps", "4000", "--every", "100", "--chunk", "500", "--seeds", "2",
                 "--until", "converged", "--out", str(out), "--quiet"]) == 0
    rows = json.loads((out / "metrics.json").read_text())
    for r in rows:
        assert r["converged_step"] is not None and r["converged_step"] <= r["steps_run"] < 4000
        assert r["steps_run"] - 500 < max(x["converged_step"] for x in rows) <= r["steps_run"]


def test_parser_does_not_import_jax():
    """--help and argument errors answer before JAX loads: building the parser (every
    subcommand's options) imports neither jax nor scipy."""
    import subprocess
    import sys
    code = ("import sys; from physarum_jax.cli.main import build_parser; build_parser(); "
            "bad = [m for m in ('jax', 'scipy') if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_events_after_the_last_step_warn_in_one_line(tmp_path, capsys):
    from physarum_jax.testing import tiny_room
    png = tiny_room(tmp_path, population=200)
    (tmp_path / "tiny.toml").write_text("[arena]\npopulation = 200\n[[events]]\nstep = 500\nremove_sources = [1]\n")
    assert main(["run", str(png), "--steps", "20", "--every", "10", "--out", str(tmp_path / "o"), "--quiet"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(err) == 1 and "tiny.toml" in err[0] and "step 500" in err[0] and "(20)" in err[0]


def test_a_lattice_narrower_than_the_removal_window_warns_in_one_line(tmp_path, capsys):
    """Corridors 5 cells wide: no 9x9 window holds more than 45 passable px, below removal_max,
    so the blob could never thin; plan says so in one line, and still runs."""
    rows = ["@" * 40] + ["@" + "." * 38 + "@"] * 5 + ["@" * 40]
    m = tmp_path / "narrow.map"
    m.write_text(f"type octile\nheight {len(rows)}\nwidth 40\nmap\n" + "\n".join(rows) + "\n")
    assert main(["plan", str(m), "--start", "2,3", "--goal", "37,3", "--scale", "1", "--max-steps", "20",
                 "--every", "10", "--out", str(tmp_path / "o"), "--quiet"]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(err) == 1 and "narrow.map" in err[0] and "45 passable px" in err[0] and "--scale" in err[0]


@pytest.mark.parametrize("when", ["start-up", "running"])
def test_ctrl_c_is_one_line_and_exit_130(tiny_png, tmp_path, when):
    # The console command, interrupted during its imports or between chunks of a run.
    import os
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "o"
    env = {**os.environ, "PHYSARUM_JAX_CACHE": "off"}
    proc = subprocess.Popen([sys.executable, "-m", "physarum_jax.cli", "run", str(tiny_png), "--steps", "20000",
                             "--every", "100", "--chunk", "100", "--seeds", "1", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    deadline = time.time() + 120
    if when == "start-up":
        time.sleep(0.5)
    else:   # wait for the first finished chunk
        while not list(out.glob("checkpoint/**/snaps_0001.npz")) and time.time() < deadline:
            time.sleep(0.1)
        assert list(out.glob("checkpoint/**/snaps_0001.npz")), "no chunk finished within 120 s"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, err)
    msg = "physarum-jax: interrupted; rerun the same command to resume"
    # One line: the message, last, after nothing but progress-bar text.
    assert err.count(msg) == 1 and err.rstrip().endswith(msg) and "Traceback" not in err, err
    other = [ln for ln in err.replace(msg, "").replace("\r", "\n").splitlines() if ln.strip() and "chunk" not in ln]
    assert not other, err
    left = [p for p in out.rglob(".*")] if out.exists() else []
    assert not left, left   # no temporary file or lock left behind
