"""Blob reading and path metrics: loops on rings, detour bands, native vs host metrics."""
import math

import jax
import numpy as np
import pytest

from physarum_jax.model.arena import HABITABLE, SOURCE, arena_from_masks
from physarum_jax.stats import blob, native
from physarum_jax.stats.metrics import ArenaOptimum, frame_summary, network_metrics, path_metrics, series_metrics
from physarum_jax.stats.octile import octile_distances
from physarum_jax.testing import two_source_arena


def ring(mask, cx, cy, r0, r1):
    ys, xs = np.mgrid[0:mask.shape[0], 0:mask.shape[1]] + 0.5
    d = np.hypot(xs - cx, ys - cy)
    mask |= (d >= r0) & (d <= r1)
    return mask


def test_loops_on_rings():
    m = np.zeros((60, 100), bool)
    assert blob.loops(ring(m.copy(), 30, 30, 10, 14)) == 1
    two = ring(ring(m.copy(), 25, 30, 10, 14), 75, 30, 10, 14)
    assert blob.loops(two) == 2
    eight = ring(ring(m.copy(), 30, 30, 10, 14), 53, 30, 10, 14)   # overlapping: a figure eight
    assert blob.loops(eight) == 2
    cut = ring(m.copy(), 30, 30, 10, 14)
    cut[:, 28:32] = False                                           # two arcs, no loop
    assert blob.loops(cut) == 0
    assert blob.loops(np.ones((10, 10), bool)) == 0


@pytest.fixture(scope="module")
def opt():
    """Optimum of the two-source arena, built once for the tests that read bands on it."""
    return ArenaOptimum(two_source_arena())


def test_straight_band_has_ratio_one_and_known_width(opt):
    a = opt.arena
    occ = np.zeros(a.shape, bool)
    occ[27:34, 8:92] = True
    m = path_metrics(occ, opt)
    assert m["path_found"] and m["n_loops"] == 0 and m["single_path"]
    assert math.isclose(m["length_ratio"], 1.0, abs_tol=1e-9)
    # A 7 x 84 px rectangle read between source centres 79 px apart: area / length.
    assert math.isclose(m["path_length"], 79.0, abs_tol=1e-9)
    assert math.isclose(m["band_width"], 7 * 84 / 79, rel_tol=1e-9)
    assert m["hausdorff"] < 1e-6
    # nearest wall to the path: the left wall (cells x <= 1) seen from source 1's cell x = 10
    assert m["clearance_min"] == 9.0 and 20 < m["clearance_mean"] < 28.5


def test_hand_drawn_detour_band_ratio(opt):
    a = opt.arena
    occ = np.zeros(a.shape, bool)
    # a 3-px band: up from source 1 to row 10, across, and down to source 2 (a rectangular detour)
    occ[10:33, 9:12] = True
    occ[10:13, 9:91] = True
    occ[10:33, 88:91] = True
    m = path_metrics(occ, opt)
    src1, src2 = opt.points
    # Centre-line length (upper bound) and the inner-corner path (lower bound), analytically.
    upper = (src1[1] - 11.5) + (src2[0] - src1[0]) + (src2[1] - 11.5)
    lower = math.hypot(12 - src1[0], 13 - src1[1]) + (88 - 12) + math.hypot(src2[0] - 88, src2[1] - 13)
    assert lower - 1e-6 <= m["path_length"] <= upper
    assert math.isclose(m["length_ratio"], m["path_length"] / (src2[0] - src1[0]), rel_tol=1e-9)
    assert m["hausdorff"] > 15


def test_disconnected_blob_and_loop_around_pillar(opt):
    a = opt.arena
    occ = np.zeros(a.shape, bool)
    occ[27:34, 8:40] = True
    occ[27:34, 60:92] = True
    m = path_metrics(occ, opt)
    assert not m["path_found"] and m["path_length"] != m["path_length"]   # nan
    occ[27:34, 40:60] = True
    occ[15:45, 40:60] = True
    occ[22:38, 45:55] = False      # a hole: the blob keeps a loop
    m = path_metrics(occ, opt)
    assert m["path_found"] and m["n_loops"] == 1 and not m["single_path"]


def test_network_metrics_four_sources():
    k = np.full((60, 100), HABITABLE, np.uint8)
    for x, y in ((10, 30), (40, 10), (60, 50), (90, 30)):
        k[y - 1:y + 2, x - 1:x + 2] = SOURCE
    a = arena_from_masks(k, population=10)
    opt = ArenaOptimum(a)
    occ = np.zeros(a.shape, bool)
    occ[29:32, 10:91] = True
    occ[10:31, 39:42] = True
    occ[29:51, 59:62] = True
    m = network_metrics(occ, opt)
    assert m["sources_connected"] and m["n_loops"] == 0
    assert 0.95 < m["network_length"] / (80 + 20 + 20) < 1.05
    assert m["mst_length"] < m["network_length"]


def test_series_readout_rule(opt):
    a = opt.arena
    full = np.zeros(a.shape, bool)
    full[2:-2, 2:-2] = True
    band = np.zeros(a.shape, bool)
    band[27:34, 8:92] = True
    broken = band.copy()
    broken[:, 49:53] = False     # wider than the 3x3 closing bridges
    frames = np.stack([full, full, band, band, band, broken])
    s = series_metrics(frames, np.arange(6) * 100, opt)
    assert s["single_path_step"] == 200 and s["converged_step"] is None   # breaks at the end
    assert s["readout_step"] == 400                                       # last thin snapshot
    assert s["series"]["connected"][:2] == [True, True] and s["series"]["path_found"][:2] == [False, False]
    s = series_metrics(frames[:5], np.arange(5) * 100, opt)
    assert s["converged_step"] == 200 and s["readout_step"] == 400
    # A blob that never thins is never a path: no readout at all.
    s = series_metrics(frames[:2], np.arange(2) * 100, opt)
    assert s["readout_step"] is None and s["readout_index"] is None


def test_filled_blob_is_never_a_path(opt):
    """Connected but filled: no path, no ratios, on the host and in the native metrics alike;
    a band's width reads as its width; an obstacle field filled between its obstacles fails
    on its spread though its bands are thin."""
    a = opt.arena
    full = np.zeros(a.shape, bool)
    full[2:-2, 2:-2] = True
    f = frame_summary(full, opt)
    assert f["connected"] and not f["path_found"] and np.isnan(f["octile_ratio"]) and f["width"] > 16
    m = path_metrics(full, opt)
    assert not m["path_found"] and np.isnan(m["length_ratio"])
    h = jax.jit(native.make_headline(a))(full)
    assert bool(h["connected"]) and not bool(h["path_found"]) and not np.isfinite(float(h["octile_ratio"]))
    band = np.zeros(a.shape, bool)
    band[27:35, 8:92] = True
    f = frame_summary(band, opt)
    assert f["path_found"] and 7 < f["width"] <= 8
    h = jax.jit(native.make_headline(a))(band)
    assert bool(h["path_found"]) and abs(float(h["width"]) - f["width"]) < 1e-4
    assert abs(float(h["octile_ratio"]) - f["octile_ratio"]) < 1e-5
    # Without the width test, the filled blob still fails on its spread (area per px of the
    # optimum) and on its cover (share of the free space); each test alone rejects it.
    g = frame_summary(full, opt, thin_width=1e9, max_cover=1.0)
    assert g["spread"] > 40 and not g["path_found"]
    g = frame_summary(full, opt, thin_width=1e9, max_spread=1e9)
    assert g["cover"] > 0.9 and not g["path_found"]
    assert frame_summary(full, opt, thin_width=1e9, max_spread=1e9, max_cover=1.0)["path_found"]


def test_closing_matches_native():
    rng = np.random.default_rng(0)
    occ = rng.random((40, 50)) < 0.45
    assert np.array_equal(blob.close(occ), np.asarray(native.close(occ)))


def test_native_metrics_match_host(small_arena, small_run):
    """In-jit reading == host reading: connectivity, width, spread, cover, path found and
    octile length.  (The 40x56 test arena's blob still covers over 30 % of it at step 600,
    so the cover limit is lifted here to see both readings.)"""
    f = jax.jit(native.make_headline(small_arena, max_cover=1.0))
    opt = ArenaOptimum(small_arena)
    pts = np.floor(small_arena.source_points()).astype(int)
    seen = set()
    for b in range(small_run.occ.shape[0]):
        for i in range(small_run.occ.shape[1]):
            occ = small_run.occ[b, i]
            h, fs = f(occ), frame_summary(occ, opt, thin_width=1e9, max_spread=1e9, max_cover=1.0)
            mask = blob.blob_mask(occ, small_arena)
            host = octile_distances(mask, tuple(pts[0]))[pts[1][1], pts[1][0]]
            assert bool(h["connected"]) == fs["connected"] == np.isfinite(host)
            if np.isfinite(host):
                assert abs(float(h["path_length"]) - host) <= 1e-5 * host    # float32 vs float64
                assert abs(float(h["width"]) - fs["width"]) <= 1e-4 * fs["width"]
                assert abs(float(h["spread"]) - fs["spread"]) <= 1e-4 * fs["spread"]
                assert abs(float(h["cover"]) - fs["cover"]) <= 1e-5
            assert bool(h["path_found"]) == frame_summary(occ, opt, max_cover=1.0)["path_found"]
            assert int(h["population"]) == occ.sum() and int(h["area"]) == mask.sum()
            seen.add(bool(h["path_found"]))
    assert seen == {True, False}    # the run passes from a filled blob to a path


def test_native_metrics_vmap(small_arena, small_run):
    """The vmapped headline equals the unbatched one, field by field and run by run."""
    one = jax.jit(native.make_headline(small_arena))
    out = jax.jit(jax.vmap(native.make_headline(small_arena)))(small_run.occ[:, -1])
    for b in range(small_run.occ.shape[0]):
        alone = one(small_run.occ[b, -1])
        assert set(alone) == set(out)
        for k, v in alone.items():
            assert out[k].shape == (small_run.occ.shape[0],) + v.shape, k
            np.testing.assert_allclose(np.asarray(out[k][b]), np.asarray(v), rtol=1e-6, err_msg=k)


def test_arena_optimum_is_kept_per_machine(monkeypatch, tmp_path):
    """The arena's any-angle optimum is stored once and read back bit for bit, without the
    visibility graph; a damaged entry is computed afresh."""
    from physarum_jax.model.arena import arena_from_masks
    from physarum_jax.stats import optimum_store
    from physarum_jax.stats.geodesic import Geodesic
    from physarum_jax.stats.metrics import ArenaOptimum
    from physarum_jax.testing import small_kind
    monkeypatch.setattr(optimum_store, "ensure_cache", lambda: str(tmp_path))
    arena = arena_from_masks(small_kind(), "small", population=1200)
    first = ArenaOptimum(arena).pair(0, 1)
    calls, real = [], Geodesic.shortest
    monkeypatch.setattr(Geodesic, "shortest", lambda self, a, b: calls.append(1) or real(self, a, b))
    again = ArenaOptimum(arena).pair(0, 1)
    assert not calls and again[0] == first[0] and np.array_equal(again[1], first[1])
    (entry,) = (tmp_path / "optima").glob("*.opt")
    entry.write_bytes(b"garbage")
    fresh = ArenaOptimum(arena).pair(0, 1)
    assert calls == [1] and fresh[0] == first[0] and np.array_equal(fresh[1], first[1])


def test_side_branches_count_dead_ends_not_ragged_edges(opt):
    """A straight band reads as a single path with no branch; a dead end 20 px off it is one
    branch and no longer a single path in spirit, though it has no loop; a ragged edge one px
    deep is no branch; a loop's far arm is one branch beside its loop."""
    band = np.zeros(opt.arena.shape, bool)
    band[28:33, 8:92] = True
    f = frame_summary(band, opt)
    assert f["path_found"] and f["single_path"] and f["n_branches"] == 0 and f["n_loops"] == 0
    ragged = band.copy()
    ragged[27, 10:90:3] = True
    assert frame_summary(ragged, opt)["n_branches"] == 0
    stub = band.copy()
    stub[33:55, 48:51] = True                                        # 22 px down from the band
    g = frame_summary(stub, opt)
    assert g["path_found"] and g["n_branches"] == 1 and g["n_loops"] == 0
    two = stub.copy()
    two[5:28, 70:73] = True                                          # and one up
    assert frame_summary(two, opt)["n_branches"] == 2
    loop = band.copy()
    loop[28:55, 30:33] = loop[28:55, 60:63] = loop[52:55, 30:63] = True
    h = frame_summary(loop, opt)
    assert h["n_loops"] == 1 and h["n_branches"] == 1 and not h["single_path"]
