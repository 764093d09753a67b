"""`plan`: point queries as source discs, vmapped queries equal single-query runs, the CLI's
outputs, and bad queries refused in one line."""
import json
from pathlib import Path

import numpy as np
import pytest

from physarum_jax.cli.main import main
from physarum_jax.errors import InputError
from physarum_jax.planner.movingai import map_arena, read_map
from physarum_jax.planner.plan import Query, query_arenas, run_plans
from physarum_jax.stats.octile import octile_length

MAP = Path(__file__).parent / "data" / "arena.map"   # Moving AI arena.map (49x49), see data/PROVENANCE.md
Q = [Query((1, 11), (44, 25)), Query((1, 39), (47, 14))]


def test_query_discs_clip_to_free_cells_and_keep_the_query_point():
    free = read_map(MAP)
    a = map_arena(MAP, (1, 11), (44, 25), source_radius=3)
    assert a.n_sources == 2 and a.query == ((1, 11), (44, 25))
    assert np.array_equal(np.floor(a.source_points()).astype(int), [[1, 11], [44, 25]])
    assert free[a.sources > 0].all()                     # discs never cover a blocked cell
    assert (a.sources == 1).sum() < 29                   # clipped at the map's edge (a full disc is 29)
    assert (map_arena(MAP, (1, 11), (44, 25), source_radius=0).sources > 0).sum() == 2


@pytest.mark.parametrize("start, goal, msg", [
    ((1, 11), (1, 11), "too close"), ((1, 11), (2, 12), "too close"), ((0, 0), (44, 25), "blocked cell"),
    ((1, 11), (90, 5), "off the map")])
def test_bad_queries(start, goal, msg):
    with pytest.raises(InputError, match=msg):
        map_arena(MAP, start, goal)


@pytest.mark.slow
def test_two_queries_in_one_batch_equal_single_query_runs(mode_queries):
    mode, queries, arenas = mode_queries
    both, res, _ = run_plans(arenas, queries, [0], 400, 100, until_converged=False, progress=False)
    if mode == "grow":
        assert res.population[:, -1].min() > 2 * res.population[:, 0].max()   # the fronts grew
    for k in range(2):
        one, r1, _ = run_plans(arenas[k:k + 1], queries[k:k + 1], [0], 400, 100, until_converged=False,
                               progress=False)
        assert np.array_equal(res.occ[k], r1.occ[0])
        keys = ("path_found", "length_ratio", "readout_step", "single_path_step")
        assert {x: both[k][x] for x in keys} == {x: one[0][x] for x in keys}
    assert not np.array_equal(res.occ[0, -1], res.occ[1, -1])   # the queries differ


@pytest.mark.slow
def test_plan_cli_writes_outputs(tmp_path, capsys):
    scen = tmp_path / "two.scen"
    scen.write_text("version 1\n" + "".join(f"0\tarena.map\t49\t49\t{q.start[0]}\t{q.start[1]}\t{q.goal[0]}\t"
                                            f"{q.goal[1]}\t50\n" for q in Q))
    out = tmp_path / "plan"
    assert main(["plan", str(MAP), "--scen", str(scen), "--max-steps", "200", "--every", "50", "--out", str(out),
                 "--quiet"]) == 0
    rows = json.loads((out / "plans.json").read_text())
    assert len(rows) == 2 and {tuple(r["start"]) for r in rows} == {q.start for q in Q}
    for r in rows:
        assert set(r) >= {"start", "goal", "path_found", "path_length", "optimal_length", "octile_optimum",
                          "length_ratio", "converged_step", "steps_run", "path"}
        assert r["steps_run"] == 200 and (r["path"] is None) == (not r["path_found"])
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 2 and "0" in s["buckets"]
    assert (out / "plans.png").stat().st_size > 0


def test_plan_cli_bad_input_is_one_line(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["plan", str(MAP), "--start", "1,11", "--goal", "1,11", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too close" in err[0] and not out.exists()
    assert main(["plan", str(MAP), "--start", "1,11", "--out", str(out)]) == 2
    assert "--goal" in capsys.readouterr().err and not out.exists()


def test_lattice_scale_measures_in_map_cells():
    """A map drawn at k x k px per cell: the same optimum in map cells (the any-angle geometry
    scales exactly; the octile optimum is taken on the map itself), the query point in the
    middle of its cell's block, and the source disc inside free space."""
    from physarum_jax.stats.metrics import ArenaOptimum
    free = read_map(MAP)
    one, three = map_arena(MAP, (1, 11), (44, 25)), map_arena(MAP, (1, 11), (44, 25), scale=3)
    assert three.shape == (3 * free.shape[0], 3 * free.shape[1]) and three.scale == 3
    assert np.array_equal(three.source_points(), 3 * one.source_points())
    o1, o3 = ArenaOptimum(one), ArenaOptimum(three)
    assert o3.pair(0, 1)[0] / 3 == pytest.approx(o1.pair(0, 1)[0], rel=1e-9)
    assert o3.octile(0, 1) / 3 == pytest.approx(o1.octile(0, 1), rel=1e-12)
    assert np.kron(free, np.ones((3, 3), bool))[three.sources > 0].all()
    with pytest.raises(InputError, match="lattice scale"):
        map_arena(MAP, (1, 11), (44, 25), scale=0)


def test_coarse_lattice_scale_measures_on_the_map():
    """--scale 1/2: n x n map cells per px, a px free only if all its cells are (walls never
    vanish); the optimum is the map's own, in lattice px (map length / 2), on the host and in
    the native metrics; the source points lie on their discs; a query whose passage closes at
    the coarser scale is refused in one line."""
    import jax

    from physarum_jax.planner.movingai import coarsen, parse_scale
    from physarum_jax.stats import native
    from physarum_jax.stats.metrics import ArenaOptimum, frame_summary
    free = read_map(MAP)
    one, half = map_arena(MAP, (1, 11), (44, 25)), map_arena(MAP, (1, 11), (44, 25), scale=0.5)
    assert half.shape == (25, 25) and half.scale == 0.5 and np.array_equal(half.reference, free)
    assert np.array_equal(half.free_space | (half.sources > 0), coarsen(free, 2))
    o1, oh = ArenaOptimum(one), ArenaOptimum(half)
    assert oh.pair(0, 1)[0] == pytest.approx(o1.pair(0, 1)[0] / 2, rel=1e-12)
    assert oh.octile(0, 1) == pytest.approx(o1.octile(0, 1) / 2, rel=1e-12)
    # The source points are the query cells' centres on the lattice, in query order, whichever
    # disc the raster order labels first (read in raster order, a goal above its start put each
    # point on the far side of the other's disc, and ratios fell below 1), so the blob path and
    # the map's optimum share their ends.
    for q in (((1, 11), (44, 25)), ((44, 25), (1, 11))):
        a = map_arena(MAP, *q, scale=0.5)
        pts = a.source_points()
        assert np.all(a.sources[tuple(np.floor(pts[:, ::-1]).astype(int).T)] > 0)
        centre = (np.array(q) + 0.5) * 0.5
        held = a.sources[tuple(np.floor(centre[:, ::-1]).astype(int).T)] > 0
        assert held.any() and np.array_equal(pts[held], centre[held])
        assert np.abs(pts - centre).max() <= 1.0   # (1, 11)'s block holds a blocked cell
    # A blob filling the coarse free space: same reading on the host and in jit, spread
    # against the map's optimum.
    occ = (half.free_space | (half.sources > 0)).astype(np.int32)
    h = jax.jit(native.make_headline(half, max_cover=1.0, thin_width=1e9, max_spread=1e9))(occ)
    fs = frame_summary(occ, oh, thin_width=1e9, max_spread=1e9, max_cover=1.0)
    assert bool(h["connected"]) and fs["connected"]
    assert float(h["spread"]) == pytest.approx(fs["spread"], rel=1e-5)
    assert float(h["octile_ratio"]) == pytest.approx(fs["octile_ratio"], rel=1e-5)
    # One-cell wall: kept.  A passage one cell wide: closed at 1/2, so its query is refused.
    wall = np.ones((8, 8), bool)
    wall[:, 3] = False
    assert not coarsen(wall, 2)[:, 1].any()
    gap = np.zeros((12, 12), bool)
    gap[1:5, 1:11] = gap[7:11, 1:11] = True
    gap[5:7, 5] = True                                        # a door 1 cell wide
    assert np.isfinite(octile_length(gap, (2, 2), (2, 9)))
    with pytest.raises(InputError, match="not connected"):
        map_arena("gap.map", (2, 2), (2, 9), free=gap, scale=0.5, source_radius=1)
    assert parse_scale("1/2") == 0.5 and parse_scale("auto") == "auto" and parse_scale("3") == 3
    for bad in ("1/5", "2/3", "0", "9", "0.5", "x"):
        with pytest.raises(InputError, match="--scale"):
            parse_scale(bad)


def test_auto_scale_coarsens_wide_maps_and_auto_islands_follow_the_scale():
    """--scale auto draws a map at 1/2 (a float) where half its free space lies in discs
    AUTO_COARSEN_WIDTH px across at 1/2, a narrower one at an integer scale; islands "auto" are
    exposure obstacles on the coarse lattice and wall at scale >= 1, and walls joined to the
    border stay wall."""
    from physarum_jax.model.arena import OBSTACLE, WALL
    from physarum_jax.planner.movingai import AUTO_COARSEN_WIDTH, auto_scale, open_fraction
    free = np.ones((120, 160), bool)
    free[:2], free[-2:], free[:, :2], free[:, -2:] = False, False, False, False
    free[50:70, 70:90] = False                                  # a pillar: a wall island
    assert open_fraction(free, 2 * AUTO_COARSEN_WIDTH) > 0.9 and auto_scale(free) == 0.5
    assert auto_scale(read_map(MAP)) == 2
    half = map_arena("open.map", (10, 60), (150, 60), free=free, scale=auto_scale(free), islands="auto")
    one = map_arena("open.map", (10, 60), (150, 60), free=free, scale=1, islands="auto")
    assert (half.kind == OBSTACLE).sum() == 100 and (half.kind[0] == WALL).all()   # the 20x20 pillar at 1/2
    assert not (one.kind == OBSTACLE).any() and (one.kind[50:70, 70:90] == WALL).all()


def test_open_fraction_tells_open_ground_from_corridors_of_the_same_skeleton_width():
    """open_fraction of a strip w cells wide is ~1 for discs up to w across and 0 beyond; an
    open square crossed by rows of 1-cell posts 6 cells apart has a narrow skeleton median, like a
    corridor network, but most of its area stays open, and only it is drawn at 1/2."""
    from physarum_jax.planner.movingai import auto_scale, corridor_width, open_fraction
    strip = np.zeros((100, 200), bool)
    strip[40:64, 10:190] = True
    assert open_fraction(strip, 24) > 0.95 and open_fraction(strip, 26) == 0.0
    corridors = np.zeros((300, 300), bool)
    for y in range(10, 290, 50):
        corridors[y:y + 24, 10:290] = True       # corridors 24 cells wide, joined by one column
    corridors[10:290, 10:34] = True
    town = np.ones((300, 300), bool)
    town[:2], town[-2:], town[:, :2], town[:, -2:] = False, False, False, False
    town[150, 20:280:7] = False                  # a row of posts: many narrow gaps
    town[20:280:7, 150] = False
    assert corridor_width(town) < 2 * corridor_width(corridors)
    assert open_fraction(town, 40) > 0.5 > open_fraction(corridors, 40)
    assert auto_scale(town) == 0.5 and auto_scale(corridors) == 1


def test_thin_islands_stay_wall_under_exposure_min_width():
    """exposure_min_width: an island thinner than it (twice its inscribed radius) stays wall,
    a thicker one becomes exposure obstacle; 0 makes every island an obstacle."""
    from physarum_jax.model.arena import OBSTACLE, WALL
    free = np.ones((60, 80), bool)
    free[:2], free[-2:], free[:, :2], free[:, -2:] = False, False, False, False
    free[20:23, 10:40] = False                 # a 3-px slab: width 2 * 2 = 4
    free[30:50, 50:70] = False                 # a 20-px block: width 2 * 10 = 20
    kw = dict(free=free, scale=1, islands="exposure", source_radius=1)
    every = map_arena("isl.map", (5, 10), (75, 55), **kw)
    some = map_arena("isl.map", (5, 10), (75, 55), exposure_min_width=11, **kw)
    assert (every.kind == OBSTACLE).sum() == 3 * 30 + 20 * 20
    assert (some.kind[20:23, 10:40] == WALL).all() and (some.kind[30:50, 50:70] == OBSTACLE).all()
    assert np.array_equal(some.free_space, every.free_space)


@pytest.mark.slow
def test_planner_preset_draws_the_map_at_its_auto_scale(tmp_path):
    """--preset planner: walls as field sinks and the automatic lattice scale (arena.map's
    corridors are about 12 cells wide: scale 2); lengths stay in map cells, so the optimum
    equals the paper preset's."""
    from physarum_jax.planner.movingai import auto_scale, corridor_width
    free = read_map(MAP)
    assert 10 < corridor_width(free) < 20 and auto_scale(free) == 2
    outs = {}
    for preset in ("paper", "planner"):
        out = tmp_path / preset
        assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--max-steps", "100", "--every", "50",
                     "--preset", preset, "--out", str(out), "--quiet"]) == 0
        outs[preset] = json.loads((out / "plans.json").read_text())[0]
        man = json.loads((out / "manifest.json").read_text())
        assert man["preset"] == preset and man["scale"] == (2 if preset == "planner" else 1)
        assert (man["occlusion_samples"], man["occluders"]) == ((7, "edge") if preset == "planner" else (0, "all"))
        assert set(outs[preset]["final_reading"]) >= {"connected", "spread", "single_path"}
        assert man["mode"] == ("grow" if preset == "planner" else "shrink")
    assert man["params"]["wall_absorption"] == 1.0 and man["params"]["division_max"] == 20
    assert outs["planner"]["scale"] == 2 and outs["paper"]["scale"] == 1
    assert outs["planner"]["octile_optimum"] == pytest.approx(outs["paper"]["octile_optimum"], rel=1e-12)
    assert outs["planner"]["optimal_length"] == pytest.approx(outs["paper"]["optimal_length"], rel=1e-9)
    assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--preset", "fast",
                 "--out", str(tmp_path / "f")]) == 2


@pytest.mark.parametrize("flag, value, msg", [("--population", "100000", "out of range 1..2054"),
                                              ("--population", "0", "out of range 1..2054"),
                                              ("--density", "5", "out of range (0, 1]"),
                                              ("--density", "-1", "out of range (0, 1]")])
def test_map_population_is_checked_before_any_work(tmp_path, capsys, flag, value, msg):
    for cmd in (
        ["run", str(MAP), "--steps", "10"],
        ["plan", str(MAP), "--preset", "paper", "--max-steps", "10", "--every", "5"],
    ):
        out = tmp_path / cmd[0]
        assert main(cmd + ["--start", "1,11", "--goal", "44,25", flag, value, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and msg in err[0] and "arena.map" in err[0] and not out.exists()


def test_wall_islands_as_exposure_obstacles(tmp_path, capsys):
    """--islands exposure: blocked cells 8-joined to the map's border stay wall, the others
    become exposure obstacles; free space, sources and the optimum do not change."""
    from physarum_jax.model.arena import OBSTACLE, WALL
    from physarum_jax.stats.metrics import ArenaOptimum
    rows = ["@" * 12] + ["@" + "." * 10 + "@"] * 8 + ["@" * 12]
    rows[3] = "@..@@......@"                           # an island of 2x2 blocked cells
    rows[4] = "@..@@......@"
    rows[6] = "@@@@@@.....@"                           # a spur joined to the border
    p = tmp_path / "islands.map"
    p.write_text("type octile\nheight 10\nwidth 12\nmap\n" + "\n".join(rows) + "\n")
    wall, isl = map_arena(p, (1, 1), (9, 8), source_radius=0), map_arena(p, (1, 1), (9, 8), source_radius=0,
                                                                         islands="exposure", scale=2)
    assert (isl.kind == OBSTACLE).sum() == 4 * 4 and isl.obstacle[6:10, 6:10].all()
    assert (isl.kind == WALL).sum() == 4 * (wall.kind == WALL).sum() - 16
    assert np.array_equal(isl.free_space, np.kron(wall.free_space, np.ones((2, 2), bool)))
    assert ArenaOptimum(isl).octile(0, 1) / 2 == pytest.approx(ArenaOptimum(wall).octile(0, 1), rel=1e-12)
    with pytest.raises(InputError, match="islands"):
        map_arena(p, (1, 1), (9, 8), islands="pillars")
    out = tmp_path / "o"
    png = Path(__file__).parents[1] / "arenas" / "fig1.png"
    assert main(["plan", str(png), "--start", "1,1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--start" in err[0] and not out.exists()


def test_queries_on_one_map_share_one_visibility_graph():
    """plan's queries share their map's Geodesic; each optimum equals the one computed alone."""
    from physarum_jax.stats.geodesic import Geodesic
    from physarum_jax.stats.metrics import ArenaOptimum
    arenas = query_arenas(MAP, Q, 3)
    geo = Geodesic(arenas[0].free_space)
    for a in arenas:
        shared, alone = ArenaOptimum(a, geo).pair(0, 1), Geodesic(a.free_space).shortest(*a.source_points())
        assert shared[0] == alone[0] and np.array_equal(shared[1], alone[1])
    other = map_arena(MAP, (1, 11), (44, 25), scale=2)
    with pytest.raises(ValueError, match="another free space"):
        ArenaOptimum(other, geo)


def test_convergence_waits_for_a_network_to_stop_withdrawing():
    """A single path converges after WINDOW steady readings; a network with a branch only
    after NETWORK_WINDOW readings with the same counts and branch area, and not while that area
    still shrinks (a dead end withdrawing); a reading without a path restarts the count."""
    from physarum_jax.planner.plan import NETWORK_WINDOW, WINDOW, Convergence

    def reading(single, area, branches=0, found=True, ratio=1.01):
        return {"path_found": found, "single_path": single and found, "octile_ratio": ratio,
                "n_loops": 0, "n_branches": branches, "branch_area": area}

    def first_settled(rows):
        c = Convergence([None], [(0, 1)])
        return next((k for k in range(len(rows)) if c.settled(rows[:k + 1])), None)

    assert first_settled([reading(True, 500)] * 12) == WINDOW - 1
    assert first_settled([reading(False, 800, 1)] * 30) == NETWORK_WINDOW - 1
    shrinking = [reading(False, 900 - 10 * k, 1) for k in range(30)]   # -1 % a snapshot
    assert first_settled(shrinking) is None
    broken = [reading(True, 500)] * 3 + [reading(True, 500, found=False)] + [reading(True, 500)] * 8
    assert first_settled(broken) == 4 + WINDOW - 1
    drifting = [reading(True, 500, ratio=1.0 + 0.003 * k) for k in range(12)]
    assert first_settled(drifting) is None


@pytest.mark.slow
def test_an_agent_cap_stops_a_flooding_run_at_the_first_snapshot_past_it():
    """``max_agents``: a growing blob is stopped at the first snapshot whose population passes
    the cap, read no later than there, and is bit for bit the uncapped run up to it."""
    from physarum_jax.planner.plan import grow_arenas
    arenas = grow_arenas(query_arenas(MAP, Q[:1], 3))
    free, res, _ = run_plans(arenas, Q[:1], [0], 600, 50, until_converged=False, progress=False, chunk_steps=100)
    pop = res.population[0]
    assert pop[-1] > pop[0]                        # grow mode: the blob grows
    cap = int(pop[len(pop) // 2])
    k = int(np.argmax(pop > cap))                  # the first snapshot past the cap
    capped, cres, _ = run_plans(arenas, Q[:1], [0], 600, 50, until_converged=False, progress=False, chunk_steps=100,
                                max_agents=cap)
    row = capped[0]
    assert free[0]["capped_step"] is None
    assert row["capped_step"] == int(res.t[k]) and row["peak_population"] == int(pop[k])
    assert row["steps_run"] < 600 and row["steps_run"] <= row["capped_step"] + 100
    assert row["readout_step"] is None or row["readout_step"] <= row["capped_step"]
    assert np.array_equal(cres.occ[0, :k + 1], res.occ[0, :k + 1])
