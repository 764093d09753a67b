"""The flow model (Tero 2007): its graph, Kirchhoff's law against analytic results, the two
solvers against each other, the shortest path on mazes with loops, batches equal to single
runs, resuming, and gradients against finite differences."""
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from physarum_jax.cli.main import main
from physarum_jax.flow.graph import build_graph
from physarum_jax.flow.kirchhoff import solver
from physarum_jax.flow.network import FlowModel, FlowStatic, make_flow_params
from physarum_jax.flow.readout import follow_flux, reading
from physarum_jax.flow.run import run_flow
from physarum_jax.model.arena import WALL
from physarum_jax.planner.generate import generate
from physarum_jax.planner.movingai import map_arena, read_map
from physarum_jax.planner.plan import Query
from physarum_jax.stats.octile import octile_length

MAP = Path(__file__).parent / "data" / "arena.map"   # Moving AI arena.map (49x49), see data/PROVENANCE.md


def ring(h=9, w=15, hole=(2, 7, 3, 12)):
    """A free rectangle with a blocked block in the middle: two routes round it."""
    free = np.ones((h, w), bool)
    y0, y1, x0, x1 = hole
    free[y0:y1, x0:x1] = False
    return free


def test_graph_has_the_octile_edges_and_cuts_no_corner():
    g = build_graph(np.ones((4, 5), bool))
    assert g.n_nodes == 20 and g.n_edges == 4 * 4 + 3 * 5 + 2 * 3 * 4
    assert np.isclose(np.sort(g.length)[-1], np.sqrt(2)) and g.length.min() == 1.0
    free = np.array([[1, 0], [1, 1]], bool)   # (0,0)-(1,1) passes the blocked (0,1): no diagonal
    g = build_graph(free)
    assert g.n_edges == 2 and set(map(tuple, g.edges)) == {(0, 1), (1, 2)}


def test_kirchhoff_matches_series_resistance_and_conserves_current():
    g = build_graph(np.ones((1, 6), bool))          # a line of 5 unit tubes
    w = jnp.asarray([1.0, 2.0, 4.0, 1.0, 0.5])       # conductances D / L
    p = solver("direct", g)(w, 1.0, 0, 5, None)
    assert np.isclose(float(p[0]), sum(1 / np.asarray(w)), rtol=1e-6) and float(p[5]) == 0.0
    g = build_graph(ring())
    w = jnp.asarray(np.random.default_rng(0).uniform(0.1, 2.0, g.n_edges), jnp.float32)
    src, snk = g.node_at(0, 4), g.node_at(14, 4)
    p = np.asarray(solver("direct", g)(w, 2.0, src, snk, None), np.float64)
    q = np.asarray(w) * (p[g.edges[:, 0]] - p[g.edges[:, 1]])
    net = np.bincount(g.edges[:, 0], q, g.n_nodes) - np.bincount(g.edges[:, 1], q, g.n_nodes)
    expect = np.zeros(g.n_nodes)
    expect[src], expect[snk] = 2.0, -2.0
    assert np.allclose(net, expect, atol=1e-5)


def test_the_two_solvers_agree():
    g = build_graph(ring())
    w = jnp.asarray(np.random.default_rng(1).uniform(1e-3, 1.0, g.n_edges), jnp.float32)
    src, snk = g.node_at(0, 4), g.node_at(14, 4)
    pd = solver("direct", g)(w, 1.0, src, snk, None)
    pc = solver("cg", g, tol=1e-7)(w, 1.0, src, snk, None)
    assert np.allclose(pd, pc, rtol=1e-4, atol=1e-4 * float(jnp.abs(pd).max()))


def test_cut_tubes_leave_the_solve_as_if_they_were_not_there():
    """Tubes of conductance 0 (cut by the step) carry nothing; the rest solve as the graph
    without them, a node they cut off holds p = 0, and both solvers agree."""
    free = ring()
    g = build_graph(free)
    rng = np.random.default_rng(2)
    w = rng.uniform(0.1, 2.0, g.n_edges)
    src, snk = g.node_at(0, 4), g.node_at(14, 4)
    cut = (g.cells[g.edges, 0] <= 1).any(1)   # every tube of the top two rows: the upper route
    w[cut] = 0.0
    p = np.asarray(solver("direct", g)(jnp.asarray(w, jnp.float32), 1.0, src, snk, None), np.float64)
    bottom = free.copy()
    bottom[:2] = False   # the same graph with the cut tubes removed
    gb = build_graph(bottom)
    keep = ~cut
    wb = dict(zip(map(tuple, g.cells[g.edges[keep]].reshape(-1, 4)), w[keep]))
    wb = np.asarray([wb[tuple(c)] for c in gb.cells[gb.edges].reshape(-1, 4)], np.float32)
    pb = np.asarray(solver("direct", gb)(jnp.asarray(wb), 1.0, gb.node_at(0, 4), gb.node_at(14, 4), None))
    on = np.asarray([gb.node_at(x, y) for y, x in g.cells])
    assert np.allclose(p[on >= 0], pb[on[on >= 0]], rtol=1e-5)
    assert np.all(p[on < 0] == 0.0)   # the nodes cut off
    pc = solver("cg", g, tol=1e-7)(jnp.asarray(w, jnp.float32), 1.0, src, snk, None)
    assert np.allclose(p[on >= 0], np.asarray(pc)[on >= 0], rtol=1e-4, atol=1e-4 * p.max())


def test_flux_readout_follows_the_current_and_never_loops():
    g = build_graph(ring())
    model = FlowModel(g)
    p = make_flow_params(g, {"noise": 0.0})
    s = model.init(p, g.node_at(0, 4), g.node_at(14, 4), jax.random.key(0))
    s = model.step(s, p)
    walk = follow_flux(g, s.flux, g.node_at(0, 4), g.node_at(14, 4))
    nodes, _ = walk
    assert nodes[0] == g.node_at(0, 4) and nodes[-1] == g.node_at(14, 4) and len(set(nodes)) == len(nodes)
    assert np.all(np.diff(np.asarray(s.potential)[nodes]) < 0)   # potentials fall along it


@pytest.mark.parametrize("rule", ["tero", "bonifaci"])
def test_a_ring_keeps_its_shorter_route_as_a_single_path(rule):
    # The hole sits above centre, so the route below it is shorter: a unique shortest path.
    free = ring(10, 15, (2, 6, 3, 12))
    g = build_graph(free)
    model = FlowModel(g, FlowStatic(rule=rule))
    p = make_flow_params(g)
    src, snk = g.node_at(0, 4), g.node_at(14, 4)
    s = model.init(p, src, snk, jax.random.key(0))
    s = jax.jit(lambda s: jax.lax.fori_loop(0, 200, lambda _, x: model.step(x, p), s))(s)
    r = reading(g, g.length, np.asarray(s.conductivity), np.asarray(s.flux), src, snk)
    assert r["path_found"] and r["single_path"]
    assert np.isclose(r["path_length"], octile_length(free, (0, 4), (14, 4)), rtol=1e-6)


@pytest.fixture(scope="module")
def maze_runs():
    """Two queries on a generated maze with loops (planner.generate), as one batch."""
    kind = generate("loops", 3, (128, 192))
    free = kind != WALL
    pts = np.argwhere(free)
    a, b = pts[0], pts[-1]
    c = pts[len(pts) // 3]
    queries = [Query((int(p[1]), int(p[0])), (int(b[1]), int(b[0]))) for p in (a, c)]
    arenas = [_point_arena(free, q) for q in queries]
    rows, res = run_flow(arenas, queries, [0], 300, 5, progress=False)
    return free, arenas, queries, rows, res


def _point_arena(free, q):
    import tempfile
    d = Path(tempfile.mkdtemp())
    lines = ["type octile", f"height {free.shape[0]}", f"width {free.shape[1]}", "map"]
    lines += ["".join("." if v else "@" for v in row) for row in free]
    (d / "m.map").write_text("\n".join(lines) + "\n")
    return map_arena(d / "m.map", q.start, q.goal, source_radius=0, free=free)


def test_flow_finds_the_octile_shortest_path_on_a_maze_with_loops(maze_runs):
    free, _, queries, rows, _ = maze_runs
    for r in rows:
        q = queries[r["query"]]
        assert r["path_found"] and r["single_path"] and r["converged_step"] is not None
        assert abs(r["octile_ratio"] - 1.0) <= 1e-4
        assert np.isclose(r["octile_optimum"], octile_length(free, q.start, q.goal))
        assert r["length_ratio"] >= 1.0 - 1e-6


def test_a_flow_batch_equals_its_single_runs(maze_runs):
    _, arenas, queries, rows, res = maze_runs
    one, r1 = run_flow(arenas[1:], queries[1:], [0], 300, 5, progress=False)
    b = 1
    assert np.array_equal(np.asarray(res.states.conductivity[b]), np.asarray(r1.states.conductivity[0]))
    assert {k: v for k, v in rows[b].items() if k != "query"} == {k: v for k, v in one[0].items() if k != "query"}


def test_a_flow_run_resumes_from_its_checkpoint(tmp_path, maze_runs):
    _, arenas, queries, _, _ = maze_runs
    full, rf = run_flow(arenas[:1], queries[:1], [0], 40, 5, until_converged=False, progress=False)
    ck = tmp_path / "ck"
    run_flow(arenas[:1], queries[:1], [0], 20, 5, until_converged=False, progress=False, checkpoint_dir=ck)
    # The same plan with a longer budget is another run; resume with the budget it was saved under.
    plan = json.loads((ck / "plan.json").read_text())
    plan["max_steps"] = 40
    (ck / "plan.json").write_text(json.dumps(plan, indent=1))
    again, ra = run_flow(arenas[:1], queries[:1], [0], 40, 5, until_converged=False, progress=False, checkpoint_dir=ck)
    assert np.array_equal(np.asarray(rf.states.conductivity), np.asarray(ra.states.conductivity))
    assert again == full


def test_gradients_of_the_dissipation_match_finite_differences():
    g = build_graph(ring())
    model = FlowModel(g)
    src, snk = g.node_at(0, 4), g.node_at(14, 4)
    base = make_flow_params(g)

    def loss(mu, cost):
        p = base.__class__(**{**base.__dict__, "mu": mu, "cost": cost})
        s = model.init(p, src, snk, jax.random.key(0))
        for _ in range(4):
            s = model.step(s, p)
        return model.dissipation(model.step(s, p), p)

    mu, cost = jnp.float32(2.0), jnp.ones(g.n_nodes, jnp.float32)
    gmu, gcost = jax.grad(loss, argnums=(0, 1))(mu, cost)
    eps = 1e-2
    fd_mu = (loss(mu + eps, cost) - loss(mu - eps, cost)) / (2 * eps)
    k = int(src) + 1
    e = jnp.zeros_like(cost).at[k].set(eps)
    fd_cost = (loss(mu, cost + e) - loss(mu, cost - e)) / (2 * eps)
    assert np.isclose(float(gmu), float(fd_mu), rtol=1e-3)
    assert np.isclose(float(gcost[k]), float(fd_cost), rtol=1e-3)


def test_plan_mode_flow_writes_outputs_and_refuses_agent_options(tmp_path, capsys):
    out = tmp_path / "flow"
    assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--mode", "flow", "--out", str(out),
                 "--quiet"]) == 0
    rows = json.loads((out / "plans.json").read_text())
    assert len(rows) == 1 and rows[0]["path_found"] and rows[0]["single_path"]
    assert abs(rows[0]["octile_ratio"] - 1.0) <= 1e-4
    assert rows[0]["octile_optimum"] == pytest.approx(octile_length(read_map(MAP), (1, 11), (44, 25)))
    assert json.loads((out / "summary.json").read_text())["median_octile_ratio"] == pytest.approx(1.0, abs=1e-4)
    assert (out / "plans.png").stat().st_size > 0
    capsys.readouterr()
    for extra, msg in ((["--max-agents", "100"], "agent modes"), (["--param", "mu=-1"], "out of range"),
                       (["--param", "deposit=5"], "unknown flow parameter")):
        bad = tmp_path / "bad"
        assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--mode", "flow", "--out", str(bad),
                     *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and msg in err[0] and not bad.exists()
    assert main(["plan", str(MAP), "--start", "1,11", "--goal", "44,25", "--rule", "bonifaci",
                 "--out", str(tmp_path / "b")]) == 2
    assert "--mode flow" in capsys.readouterr().err
