"""Generated bad input (hypothesis), in-process: sidecars, .map files and command lines.
Every case is either accepted or refused with one InputError line: never another
exception, a traceback, or a file left behind."""
from pathlib import Path

import pytest

from physarum_jax.io import tomllib  # tomli on Python 3.10

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from physarum_jax.cli.main import main  # noqa: E402
from physarum_jax.errors import InputError  # noqa: E402
from physarum_jax.model.arena import load_arena  # noqa: E402
from physarum_jax.planner.movingai import map_arena  # noqa: E402
from physarum_jax.testing import tiny_room  # noqa: E402

FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

scalars = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=5), st.just([]), st.lists(st.integers(-5, 50), max_size=3),
                    st.lists(st.lists(st.one_of(st.integers(-5, 50), st.booleans()), max_size=3), max_size=3))
arena_keys = st.sampled_from(["obstacle_mode", "coverage", "population", "density", "sources", "bogus"])
param_keys = st.sampled_from(["sensor_offset", "damping", "division_interval", "removal_max", "random_side", "nope"])
event_keys = st.sampled_from(["step", "remove_sources", "wall_repellent", "obstacle_repellent", "x"])


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(v, "nan" if v != v else repr(v))
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


@st.composite
def sidecars(draw):
    lines = []
    if draw(st.booleans()):
        lines.append("[arena]")
        lines += [f"{k} = {_toml_value(draw(scalars))}" for k in draw(st.lists(arena_keys, max_size=3, unique=True))]
    if draw(st.booleans()):
        lines.append("[params]")
        lines += [f"{k} = {_toml_value(draw(scalars))}" for k in draw(st.lists(param_keys, max_size=3, unique=True))]
    for _ in range(draw(st.integers(0, 2))):
        lines.append("[[events]]")
        lines += [f"{k} = {_toml_value(draw(scalars))}" for k in draw(st.lists(event_keys, max_size=3, unique=True))]
    if draw(st.booleans()):
        lines.insert(0, draw(st.sampled_from(["arena = 5", "params = [1, 2]", "events = 3", "[[arena]]", "x = 1"])))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return tiny_room(tmp_path_factory.mktemp("fuzz"), population=300)


@FAST
@given(body=sidecars())
def test_fuzzed_sidecars(room, body):
    try:
        tomllib.loads(body)
    except tomllib.TOMLDecodeError:
        pass   # the loader must say "invalid TOML" in one line, checked below all the same
    room.with_suffix(".toml").write_text(body)
    try:
        load_arena(room)
    except InputError as e:
        assert "\n" not in str(e) and (str(room.with_suffix(".toml")) in str(e) or str(room) in str(e))


map_lines = st.lists(st.text(alphabet=".@TGSOWx \t", min_size=0, max_size=12), min_size=0, max_size=8)


@FAST
@given(
    h=st.one_of(st.integers(-5, 10), st.just(10**13), st.text(max_size=3)),
    w=st.one_of(st.integers(-5, 12), st.just(10**13), st.text(max_size=3)),
    rows=map_lines,
    start=st.tuples(st.integers(-3, 12), st.integers(-3, 12)),
    goal=st.tuples(st.integers(-3, 12), st.integers(-3, 12)),
)
def test_fuzzed_maps(tmp_path_factory, h, w, rows, start, goal):
    p = tmp_path_factory.mktemp("maps") / "m.map"
    p.write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n")
    try:
        map_arena(p, start, goal)
    except InputError as e:
        assert "\n" not in str(e)


bad_numbers = st.sampled_from(["-5", "0", "nan", "inf", "x", "1e400", "18446744073709551616", "", "-1,0", "3.5"])
flags = st.sampled_from(["--steps", "--seeds", "--every", "--chunk", "--seed0", "--param", "--population",
                         "--density", "--start", "--goal", "--source-radius", "--max-steps", "--sample"])


class Accepted(Exception):
    """Raised instead of simulating: the command line got past every check."""


# Every module that binds run_batch by name, each patched where it is used.  Importing them
# first matters: a module first imported under the patch would keep the fake for good.
SIMULATING = ("runs.batch", "planner.plan", "studies.reproduce", "studies.sweep", "studies.tune")


@pytest.fixture
def no_simulation(monkeypatch):
    import importlib

    def accepted(*a, **k):
        raise Accepted
    modules = [importlib.import_module(f"physarum_jax.{name}") for name in SIMULATING]   # all before any patch
    for module in modules:
        monkeypatch.setattr(module, "run_batch", accepted)


@FAST
@given(cmd=st.sampled_from(["run", "plan", "optimum", "reproduce", "study", "tune", "sweep"]), flag=flags,
       value=bad_numbers,
       extra=st.lists(st.sampled_from(["--quiet", "--bogus", "--until", "converged", "--engine", "x"]), max_size=2))
def test_fuzzed_command_lines(room, tmp_path_factory, capsys, no_simulation, cmd, flag, value, extra):
    out = tmp_path_factory.mktemp("cli") / "never"
    spec = room.parent / f"{cmd}_spec.toml"   # a valid spec: only the flags can be wrong
    spec.write_text(f'arena = "{room.name}"\nsteps = 20\n' + (
        "[tune]\nsensor_offset = { lo = 5.0, hi = 9.0 }\n" if cmd == "tune" else "every = 10\n"))
    target = {"run": str(room), "plan": str(Path(__file__).parent / "data" / "arena.map"),
              "optimum": str(room), "reproduce": "fig1", "study": str(room), "tune": str(spec),
              "sweep": str(spec)}[cmd]
    argv = [cmd, target, flag, value, *extra]
    if cmd in ("run", "plan", "reproduce", "tune", "sweep"):
        argv += ["--out", str(out)]
    if flag == "--param":
        argv[3] = f"damping={value}"
    try:
        code = main(argv)
    except Accepted:
        return          # a valid command line: it reached the simulation
    err = capsys.readouterr().err.strip().splitlines()
    if code == 0:
        return          # optimum and study print their results
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], (argv, err)
    assert not out.exists(), argv
