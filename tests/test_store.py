"""The store: self-checking entries, a size cap with LRU eviction, cache info and clear, and
writes that fail on a full disk without a traceback or a lost checkpoint."""
import errno
import json
import os
import time

import numpy as np
import pytest

from physarum_jax.cli.main import main
from physarum_jax.model.step import Model
from physarum_jax.runs import store
from physarum_jax.runs.batch import run_batch


def test_sealed_entries_check_their_key_and_bytes(tmp_path, capsys):
    p = tmp_path / "executables" / "k1.exe"
    p.parent.mkdir()
    p.write_bytes(store.seal("k1", b"payload"))
    assert store.unseal(p, "k1") == b"payload"
    assert store.unseal(tmp_path / "absent.exe", "x") is None and capsys.readouterr().err == ""
    for bad, why in ((store.seal("k2", b"payload"), "another entry"),          # another program's bytes
                     (store.seal("k1", b"payload")[:-2], "checksum"),        # truncated
                     (store.seal("k1", b"payload").replace(b"pay", b"bay"), "checksum"),   # a flipped byte
                     (b"old pickle", "not a store entry")):
        p.write_bytes(bad)
        assert store.unseal(p, "k1") is None
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(p) in err[0] and why in err[0] and "afresh" in err[0]
        assert not p.exists()                                            # dropped, to be written again


def _entry(path, size, age):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)
    t = time.time() - age
    os.utime(path, (t, t))


def test_eviction_removes_least_recently_used_first(tmp_path, monkeypatch):
    _entry(tmp_path / "executables" / "old.exe", 400, 300)
    _entry(tmp_path / "optima" / "mid.opt", 300, 200)
    _entry(tmp_path / "jit_f-abc-cache", 200, 100)          # JAX's own entry
    _entry(tmp_path / "executables" / "new.exe", 100, 0)
    store.touch(tmp_path / "executables" / "old.exe")       # used just now: the newest
    assert store.info(tmp_path)["bytes"] == 1000
    freed = store.evict(tmp_path, cap=700)
    assert freed == 300 and not (tmp_path / "optima" / "mid.opt").exists()
    assert store.evict(tmp_path, cap=0, keep=tmp_path / "executables" / "new.exe") == 600
    assert [p.name for p in tmp_path.rglob("*") if p.is_file()] == ["new.exe"]
    monkeypatch.setenv("PHYSARUM_JAX_CACHE_MAX", "1.5K")
    assert store.cap_bytes() == 1536
    monkeypatch.setenv("PHYSARUM_JAX_CACHE_MAX", "4GB")
    assert store.cap_bytes() == 4 * 1024 ** 3


def test_cache_info_and_clear_commands(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PHYSARUM_JAX_CACHE", str(tmp_path))
    _entry(tmp_path / "executables" / "a.exe", 1000, 0)
    _entry(tmp_path / "optima" / "b.opt", 500, 0)
    (tmp_path / "notes.txt").write_text("the user's own file")
    assert main(["cache", "info"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["path"] == str(tmp_path) and info["entries"] == 2 and info["bytes"] == 1500
    assert main(["cache", "clear"]) == 0
    assert "removed 2 entries" in capsys.readouterr().out
    assert store.info(tmp_path)["entries"] == 0 and (tmp_path / "notes.txt").exists()
    monkeypatch.setenv("PHYSARUM_JAX_CACHE_MAX", "lots")
    assert main(["cache", "info"]) == 2
    assert "PHYSARUM_JAX_CACHE_MAX" in capsys.readouterr().err


@pytest.mark.slow
def test_swapped_program_entries_are_compiled_afresh(small_model, monkeypatch, tmp_path, capsys):
    """Two stored programs with their bytes swapped: neither is loaded; both are compiled again,
    with one warning each, stored again, and the run has the same bits."""
    from physarum_jax.runs import compile_cache
    monkeypatch.setattr(compile_cache, "executable_dir", lambda: tmp_path / "executables")
    m = Model.build(small_model.arena, capacity=1303)   # programs no other test compiles
    run = lambda: run_batch(m, m.params(), [2], 60, 30, chunk_steps=60, compaction=False)  # noqa: E731
    first = run()
    a, b = sorted((tmp_path / "executables").glob("*.exe"))
    da, db = a.read_bytes(), b.read_bytes()
    a.write_bytes(db)
    b.write_bytes(da)
    compile_cache.forget_loaded()
    capsys.readouterr()
    again = run()
    err = [ln for ln in capsys.readouterr().err.splitlines() if "store entry" in ln]
    assert len(err) == 2 and all("another entry" in ln for ln in err)
    for x, y in zip(first.occ, again.occ):
        assert np.array_equal(x, y)
    assert store.unseal(a, a.stem) is not None and store.unseal(b, b.stem) is not None


@pytest.mark.slow
def test_the_store_stays_under_its_cap(small_model, monkeypatch, tmp_path):
    """Programs of three models into a store capped at about two of them: after each run the
    store holds at most its cap, the newest entry kept."""
    from physarum_jax.runs import compile_cache
    monkeypatch.setattr(compile_cache, "executable_dir", lambda: tmp_path / "executables")
    sizes = []
    for cap_slots in (1305, 1307, 1309):
        m = Model.build(small_model.arena, capacity=cap_slots)
        run_batch(m, m.params(), [0], 30, 30, chunk_steps=30, compaction=False)
        sizes.append(store.info(tmp_path)["bytes"])
        if len(sizes) == 1:   # cap at a little more than one model's programs
            monkeypatch.setenv("PHYSARUM_JAX_CACHE_MAX", str(int(sizes[0] * 1.2)))
        else:
            assert store.info(tmp_path)["bytes"] <= int(sizes[0] * 1.2)
    assert store.info(tmp_path)["programs"] >= 1


def _fail_writes(monkeypatch, after):
    """Make every write after the first ``after`` fail as a full disk would."""
    import physarum_jax.io as pio
    real, count = pio.os.replace, [0]

    def replace(src, dst):
        count[0] += 1
        if count[0] > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)
    monkeypatch.setattr(pio.os, "replace", replace)


@pytest.mark.parametrize("after", [1, 3])
def test_a_full_disk_is_one_line_and_the_run_resumes(tmp_path, monkeypatch, capsys, after):
    """A run whose writes start failing (checkpoint chunks, then outputs) stops with one line and
    exit status 1, leaves no temporary file, and the same command resumes to the result of an
    uninterrupted run, byte for byte."""
    from physarum_jax.testing import tiny_room
    tiny_png = tiny_room(tmp_path, population=700, name="tiny")
    argv = lambda out: ["run", str(tiny_png), "--steps", "60", "--every", "20", "--chunk", "20", "--seeds",  # noqa: E731
                        "2", "--out", str(out), "--quiet"]
    assert main(argv(tmp_path / "clean")) == 0
    capsys.readouterr()
    with monkeypatch.context() as mp:
        _fail_writes(mp, after)
        assert main(argv(tmp_path / "o")) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "rerun the same command" in err[0], err
    assert str(tmp_path / "o") in err[0]
    assert not [p for p in (tmp_path / "o").rglob(".*")]                   # no temporary or lock file
    assert main(argv(tmp_path / "o")) == 0
    for name in ("metrics.json", "final.png"):
        assert (tmp_path / "o" / name).read_bytes() == (tmp_path / "clean" / name).read_bytes()


@pytest.mark.parametrize("cmd, output", [("plan", "plans.json"), ("sweep", "results.csv"),
                                         ("reproduce", "fig1/metrics.json"),
                                         pytest.param("tune", "tune.json", marks=pytest.mark.slow)])
def test_a_full_disk_is_one_line_in_every_command(tmp_path, monkeypatch, capsys, cmd, output):
    """Each command whose first write fails stops with one line and exit status 1, leaves no
    temporary file, and the same command then finishes with the output of a clean run."""
    from physarum_jax.testing import tiny_room
    png = tiny_room(tmp_path, population=300, name="t")
    (tmp_path / "spec.toml").write_text('arena = "t.png"\nsteps = 40\nevery = 20\nseeds = [0]\n'
                                        '[grid]\nsensor_offset = [5.0]\n')
    (tmp_path / "tune.toml").write_text('arena = "t.png"\nsteps = 40\ngenerations = 1\npopulation_size = 2\n'
                                        'seeds = 1\nvalidation_seeds = 1\nheldout_seeds = 2\n'
                                        '[tune]\nsensor_offset = { lo = 5.0, hi = 9.0 }\n')
    argv = lambda out: {  # noqa: E731
        "plan": ["plan", str(png), "--max-steps", "40", "--every", "20", "--out", str(out), "--quiet"],
        "sweep": ["sweep", str(tmp_path / "spec.toml"), "--out", str(out), "--quiet"],
        "reproduce": ["reproduce", "fig1", "--smoke", "--seeds", "1", "--out", str(out), "--quiet"],
        "tune": ["tune", str(tmp_path / "tune.toml"), "--out", str(out), "--quiet"]}[cmd]
    assert main(argv(tmp_path / "clean")) == 0
    capsys.readouterr()
    with monkeypatch.context() as mp:
        _fail_writes(mp, 0)
        assert main(argv(tmp_path / "o")) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0], err
    assert not list((tmp_path / "o").rglob(".*"))      # no temporary or lock file (or no folder at all)
    assert main(argv(tmp_path / "o")) == 0
    assert (tmp_path / "o" / output).read_bytes() == (tmp_path / "clean" / output).read_bytes()
