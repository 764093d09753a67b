"""Arena loading: palette, sidecar, and one clear message for every kind of bad input."""
from PIL import Image
import numpy as np
import pytest

from physarum_jax.errors import InputError
from physarum_jax.model.arena import HABITABLE, OBSTACLE, SOURCE, WALL, classify, load_arena


def write_png(path, grey):
    Image.fromarray(np.asarray(grey, np.uint8)).save(path)
    return path


def basic(h=20, w=30):
    g = np.full((h, w), 100, np.uint8)
    g[2:-2, 2:-2] = 0
    g[9:11, 4:6] = 255
    g[9:11, 24:26] = 255
    return g


def test_palette_boundaries():
    g = np.array([[0, 31, 32, 159, 160, 223, 224, 255]], np.uint8)
    assert classify(g).tolist() == [[HABITABLE] * 2 + [WALL] * 2 + [OBSTACLE] * 2 + [SOURCE] * 2]


def test_load_basic(tmp_path):
    a = load_arena(write_png(tmp_path / "a.png", basic()))
    assert a.n_sources == 2 and a.shape == (20, 30)
    assert a.population == round(0.8 * a.coverable.sum())
    # raster order numbering: both sources start on row 9, the left one first
    assert a.sources[9, 4] == 1 and a.sources[9, 24] == 2


def test_sidecar_numbering_params_events(tmp_path):
    p = write_png(tmp_path / "a.png", basic())
    (tmp_path / "a.toml").write_text("""
[arena]
population = 100
sources = [[24, 9], [4, 9]]
[params]
damping = 0.8
[[events]]
step = 50
remove_sources = [2]
""")
    a = load_arena(p)
    assert a.population == 100 and a.sources[9, 24] == 1 and a.params == {"damping": 0.8}
    assert a.events[0]["remove_sources"] == [2]


@pytest.mark.parametrize("body, msg", [
    ("[arena]\nbogus = 1\n", "unknown key 'bogus' in \\[arena\\]"),
    ("[nope]\n", "unknown section or key 'nope'"),
    ("[params]\nsensor_angel = 3\n", "unknown parameter 'sensor_angel'"),
    ("[params]\ndamping = 1.5\n", r"damping=1.5 out of range \[0.0, 1.0\]"),
    ("[params]\ndivision_interval = 2.5\n", "must be an integer"),
    ("[arena]\npopulation = 999999\n", "population 999999 out of range"),
    ("[arena]\ndensity = 0\n", "density 0.0 out of range"),
    ("[arena]\nobstacle_mode = 'soft'\n", "obstacle_mode 'soft' is not one of"),
    ("[arena]\npopulation = 'many'\n", "must be an integer"),
    ("[arena]\nsources = [[0, 0], [4, 9]]\n", r"point \(x=0, y=0\) is not on a source pixel"),
    ("[arena]\nsources = [[4, 9]]\n", "lists 1 points but the image has 2 sources"),
    ("[[events]]\nstep = 5\nremove_sources = [3]\n", "remove_sources names 3"),
    ("[[events]]\nstep = -1\nwall_repellent = 1.0\n", "step -1 is negative"),
    ("[[events]]\nstep = 5\n", "event does nothing"),
    ("[[events]]\nstep = 5\nwall_repellent = -1.0\n", "must be in \\[0, 1e6\\]"),
    ("[[events]]\nstep = 5\nwall_repellent = 1e300\n", "must be in \\[0, 1e6\\]"),
    ("[[events]]\nstep = 5000000000\nwall_repellent = 1.0\n", "int32 step counter"),
    ("[arena\n", "invalid TOML"),
    ("arena = 5\n", "arena must be a table"),
    ("[[arena]]\npopulation = 3\n", "arena must be a table"),
    ("params = 3\n", "params must be a table"),
    ("params = [1, 2]\n", "params must be a table"),
    ("events = [1, 2]\n", "events must be an array of tables"),
    ("[arena]\nsources = [[true, 11], [19, 11]]\n", "not \\[x, y\\] integers"),
    ("[[events]]\nstep = 5\nremove_sources = [true]\n", "remove_sources names True"),
    ("[[events]]\nstep = 5\nremove_sources = []\n", "remove_sources is empty"),
])
def test_sidecar_errors(tmp_path, body, msg):
    p = write_png(tmp_path / "a.png", basic())
    (tmp_path / "a.toml").write_text(body)
    with pytest.raises(InputError, match=msg) as e:
        load_arena(p)
    assert "a.toml" in str(e.value)


def test_image_errors(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="junk.png: cannot read image"):
        load_arena(tmp_path / "junk.png")
    with pytest.raises(InputError, match="no such file"):
        load_arena(tmp_path / "missing.png")
    rgb = np.repeat(basic()[..., None], 3, -1)
    rgb[5, 7] = (255, 0, 0)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    with pytest.raises(InputError, match=r"non-grey colour.*pixel \(x=7, y=5\)"):
        load_arena(tmp_path / "c.png")
    g = basic()
    g[g == 0] = 100
    with pytest.raises(InputError, match="no habitable"):
        load_arena(write_png(tmp_path / "d.png", g))
    g = basic()
    g[g == 255] = 0
    with pytest.raises(InputError, match="no source"):
        load_arena(write_png(tmp_path / "e.png", g))
    g = basic()
    g[0, 0] = 255   # a source in the wall, away from habitable cells
    with pytest.raises(InputError, match=r"has no habitable neighbour at pixel \(x=0, y=0\)"):
        load_arena(write_png(tmp_path / "f.png", g))


def test_grey_rgb_accepted(tmp_path):
    rgb = np.repeat(basic()[..., None], 3, -1)
    Image.fromarray(rgb).save(tmp_path / "g.png")
    assert load_arena(tmp_path / "g.png").n_sources == 2


def test_modes_and_coverage(tmp_path):
    g = basic()
    g[6:14, 12:16] = 190
    p = write_png(tmp_path / "o.png", g)
    a = load_arena(p)
    assert a.obstacle_mode == "exposure" and a.coverage == "all"
    assert a.passable[8, 13] and a.coverable[8, 13] and not a.free_space[8, 13]
    s = load_arena(p, obstacle_mode="solid")
    assert s.coverage == "habitable" and not s.passable[8, 13] and not s.obstacle.any()


def test_other_formats_named_png_and_huge_headers_are_refused(tmp_path):
    import struct
    import zlib

    from PIL import Image

    from physarum_jax.errors import InputError
    from physarum_jax.model.arena import load_arena
    g = np.zeros((30, 40), np.uint8)
    g[5, 5] = g[20, 30] = 255
    for fmt in ("JPEG", "BMP", "GIF"):
        Image.fromarray(g).save(tmp_path / "x.png", format=fmt)
        with pytest.raises(InputError, match=f"is a {fmt} image, not a PNG"):
            load_arena(tmp_path / "x.png")

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    for w in (5000, 20000):   # over our limit; over Pillow's bomb limit
        ihdr = struct.pack(">IIBBBBB", w, w, 8, 0, 0, 0, 0)
        (tmp_path / "big.png").write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) +
                                           chunk(b"IDAT", zlib.compress(b"\0" * 10)) + chunk(b"IEND", b""))
        with pytest.raises(InputError, match="exceeds"):
            load_arena(tmp_path / "big.png")


@pytest.mark.parametrize("width", [1, 4, 8, 9, 12])
def test_window_room_is_the_widest_window_a_corridor_holds(width):
    """A straight corridor ``width`` px wide: a 9x9 window on it holds 9 * min(width, 9) px,
    whatever the walls outside it; an open arena holds the whole window."""
    from physarum_jax.model.arena import arena_from_masks
    kind = np.full((40, 60), WALL, np.uint8)
    kind[10:10 + width, 3:57] = HABITABLE
    kind[10, 3] = kind[10, 56] = SOURCE
    assert arena_from_masks(kind).window_room(9) == 9 * min(width, 9)
    assert arena_from_masks(kind).window_room(3) == 3 * min(width, 3)
    assert arena_from_masks(np.zeros((12, 12), np.uint8)).window_room(9) == 81
