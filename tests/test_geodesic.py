"""Geodesic optima: analytic cases and agreement with independent benchmark optima."""
import ast
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from physarum_jax.planner.movingai import read_map, read_scen
from physarum_jax.stats.geodesic import FreeSpace, Geodesic
from physarum_jax.stats.octile import octile_length, octile_path, route_reach

DATA = Path(__file__).parent / "data"
BENCH = Path(__file__).resolve().parents[1] / "benchmarks"   # the repository's benchmark maps


def test_straight_corridor():
    free = np.zeros((5, 40), bool)
    free[1:4, :] = True
    assert octile_length(free, (0, 2), (39, 2)) == 39
    assert math.isclose(Geodesic(free).shortest((0.5, 2.5), (39.5, 2.5))[0], 39.0)


def test_l_shape():
    # An L-shaped corridor of width 1 between cell centres: any-angle must go round the corner.
    free = np.zeros((20, 20), bool)
    free[2, 2:15] = True
    free[2:15, 14] = True
    assert octile_length(free, (2, 2), (14, 14)) == 24
    length, poly = Geodesic(free).shortest((2.5, 2.5), (14.5, 14.5))
    # any-angle cuts the inner corner point (14, 3)
    assert math.isclose(length, 2 * math.hypot(11.5, 0.5), rel_tol=1e-12)
    assert poly.tolist() == [[2.5, 2.5], [14.0, 3.0], [14.5, 14.5]]
    # width-3 corridor: the path cuts the inner corner (14, 4) (lattice point), analytically
    free = np.zeros((20, 20), bool)
    free[1:4, 1:16] = True
    free[1:16, 13:16] = True
    a, b, c = np.array([2.5, 2.5]), np.array([13.0, 4.0]), np.array([14.5, 14.5])
    want = np.hypot(*(b - a)) + np.hypot(*(c - b))
    assert math.isclose(Geodesic(free).shortest(a, c)[0], want, rel_tol=1e-9)


def test_disc_obstacle_tangent_and_arc():
    n, r, cx, cy = 101, 20, 50.0, 50.0
    ys, xs = np.mgrid[0:n, 0:n] + 0.5
    free = (xs - cx) ** 2 + (ys - cy) ** 2 > r ** 2
    a, b = (5.5, 50.5), (95.5, 50.5)

    def analytic(rr):
        d = 45.0
        t = math.sqrt(d * d - rr * rr)
        arc = rr * (math.pi - 2 * math.acos(rr / d))
        return 2 * t + arc

    got = Geodesic(free).shortest(a, b)[0]
    # The pixel disc lies between radius r - 0.5 and r + 0.71: the optimum is bracketed.
    assert analytic(r - 0.5) <= got <= analytic(r + 0.71)
    assert abs(got / analytic(r) - 1) < 0.01


def test_polyline_is_free_and_measures_its_length():
    free = np.ones((30, 30), bool)
    free[5:25, 10:12] = False
    free[5:7, 10:25] = False
    fs = FreeSpace(free)
    length, poly = fs.shortest((2, 15), (28, 15))
    seg = sum(math.dist(p, q) for p, q in zip(poly[:-1], poly[1:]))
    assert math.isclose(seg, length) and all(fs.segment_free(p, q) for p, q in zip(poly[:-1], poly[1:]))
    ol, opoly = octile_path(free, (2, 15), (27, 15))
    assert opoly[0].tolist() == [2.5, 15.5] and ol >= length - 1


def test_pinch_points_are_not_passable():
    # Two blocked cells touching at a corner seal a gap: Polyanya's convention.
    free = np.ones((2, 2), bool)
    free[0, 1] = free[1, 0] = False
    assert not FreeSpace(free).segment_free((0.5, 0.5), (1.5, 1.5))
    assert math.isinf(Geodesic(free).shortest((0.5, 0.5), (1.5, 1.5))[0])
    assert math.isinf(octile_length(free, (0, 0), (1, 1)))


def test_moving_ai_sample_octile():
    free = read_map(DATA / "arena.map")
    for s in read_scen(DATA / "arena.map.scen"):
        assert abs(octile_length(free, s.start, s.goal) - s.optimal) < 1e-4   # file rounds to 5 decimals


def test_polyanya_sample_euclidean():
    free = read_map(DATA / "arena.map")
    fs = FreeSpace(free)
    with open(DATA / "arena_polyanya_euclid.csv") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))][1:]
    for sx, sy, gx, gy, ref in rows:
        got = fs.shortest((float(sx), float(sy)), (float(gx), float(gy)))[0]
        assert abs(got - float(ref)) <= 1e-4 + 1e-3 * float(ref)   # reference has 5-6 digits


def _scen_sample(name, k):
    sc = read_scen(BENCH / "movingai" / f"{name}.map.scen")
    idx = np.random.default_rng(0).choice(len(sc), k, replace=False)
    return [sc[i] for i in idx]


@pytest.mark.parametrize(
    "name", ["arena2", "8room_000", "Berlin_0_512", "maze512-1-0", "maze512-32-9", "random512-10-0"]
)
def test_moving_ai_maps_octile_sample(name):
    free = read_map(BENCH / "movingai" / f"{name}.map")
    for s in _scen_sample(name, 3):
        assert abs(octile_length(free, s.start, s.goal) - s.optimal) < 1e-4


def _anyangle_rows(name):
    B = BENCH / "anyangle"
    anya = [ln.split(";") for ln in (B / f"anya_{name}_result.csv").read_text().splitlines()[1:]]
    poly = [ln.split(";") for ln in (B / f"polyanya_{name}_result.csv").read_text().splitlines()[1:]]
    return [(ast.literal_eval(a[7]), ast.literal_eval(a[8]), float(p[7])) for a, p in zip(anya, poly)]


@pytest.mark.parametrize("name", ["AR0500SR", "maze512-2-5", "random512-20-0"])
def test_anyangle_maps_sample(name):
    fs = FreeSpace(read_map(BENCH / "anyangle" / f"{name}.map"))
    rows = _anyangle_rows(name)
    # rows 55 and 109 of random512-20-0 start on a pinch point / squeeze past one (regressions)
    for s, g, ref in [rows[i] for i in (0, 1, 2, 55, 109)]:
        got = fs.shortest(s, g)[0]
        assert ref - 1e-6 <= got <= ref * 1.001     # never shorter than the optimum; within 0.1 %


@pytest.mark.hours
def test_all_benchmark_scenarios():
    for name in ["arena", "arena2", "8room_000", "Berlin_0_512", "maze512-1-0", "maze512-32-9", "random512-10-0"]:
        free = read_map(BENCH / "movingai" / f"{name}.map")
        for s in read_scen(BENCH / "movingai" / f"{name}.map.scen"):
            assert abs(octile_length(free, s.start, s.goal) - s.optimal) < 1e-4, (name, s)
    for name in ["AR0500SR", "maze512-2-5", "random512-20-0"]:
        fs = FreeSpace(read_map(BENCH / "anyangle" / f"{name}.map"))
        for s, g, ref in _anyangle_rows(name):
            assert ref - 1e-6 <= fs.shortest(s, g)[0] <= ref * 1.001


def test_route_reach_is_the_longest_dead_end():
    """A corridor with two dead-end branches off its route: the reach is the longer branch,
    measured from the route; a free cell beyond a corner counts by its octile distance."""
    free = np.zeros((20, 30), bool)
    free[2, 1:29] = True                 # the route, (1, 2) -> (28, 2)
    free[3:10, 8] = True                 # a dead end 7 cells long
    free[3:15, 20] = True                # one 12 cells long
    free[14, 21:24] = True               # ... turning right for 3 more
    assert route_reach(free, (1, 2), (28, 2)) == 15
    assert route_reach(free, (1, 2), (8, 9)) == 12 + 12 + 3   # from (8, 2): along to x=20, down, right
    free[5, 1] = True                    # unreachable cell: not in the component
    assert route_reach(free, (1, 2), (28, 2)) == 15
    assert math.isinf(route_reach(free, (1, 2), (1, 5)))
