"""Pictures: arena + blob frames, montages, GIFs and the gamma-corrected gradient field."""
from __future__ import annotations

from PIL import Image, ImageDraw
import numpy as np

from ..io import save_image
from ..model.arena import HABITABLE, OBSTACLE, SOURCE, WALL

_ARENA_GREY = {HABITABLE: 0, WALL: 90, OBSTACLE: 170, SOURCE: 255}
BLOB = np.array([255, 200, 40], np.uint8)   # agents drawn in amber over the grey arena


def arena_rgb(kind: np.ndarray) -> np.ndarray:
    g = np.zeros(kind.shape, np.uint8)
    for k, v in _ARENA_GREY.items():
        g[kind == k] = v
    return np.repeat(g[..., None], 3, -1)


def frame_rgb(kind, occ) -> np.ndarray:
    """(H, W, 3) uint8: arena greys, occupied cells amber, source px white on top."""
    img = arena_rgb(kind)
    img[np.asarray(occ, bool)] = BLOB
    img[kind == SOURCE] = 255
    return img


def field_rgb(trail: np.ndarray, gamma=0.6) -> np.ndarray:
    """Fig. 8 style: attractant bright, zero mid-grey, repellent dark, gamma-corrected."""
    t = np.asarray(trail, np.float64)
    m = max(np.abs(t).max(), 1e-12)
    v = np.sign(t) * (np.abs(t) / m) ** gamma
    g = np.clip(127.5 + 127.5 * v, 0, 255).astype(np.uint8)
    return np.repeat(g[..., None], 3, -1)


def upscale(img, scale):
    return np.kron(img, np.ones((scale, scale, 1), np.uint8)) if scale > 1 else img


def label(img: np.ndarray, text: str) -> Image.Image:
    im = Image.fromarray(img)
    pad = Image.new("RGB", (im.width, im.height + 14), (255, 255, 255))
    pad.paste(im, (0, 14))
    ImageDraw.Draw(pad).text((3, 1), text, fill=(0, 0, 0))
    return pad


def montage(panels, cols) -> Image.Image:
    """Lay labelled panels (PIL images of equal size) out in rows of ``cols``."""
    w, h = panels[0].size
    rows = -(-len(panels) // cols)
    out = Image.new("RGB", (cols * w + (cols - 1) * 4, rows * h + (rows - 1) * 4), (255, 255, 255))
    for i, p in enumerate(panels):
        out.paste(p, ((i % cols) * (w + 4), (i // cols) * (h + 4)))
    return out


def save_gif(frames, path, ms=80):
    ims = [Image.fromarray(f) if isinstance(f, np.ndarray) else f for f in frames]
    save_image(path, ims[0], save_all=True, append_images=ims[1:], duration=ms, loop=0)


def first_of_each_query(rows, max_panels=16):
    """(index, row) of the first row (seed) of each query in ``rows``, at most ``max_panels``."""
    seen = []
    for b, r in enumerate(rows):
        if r["query"] not in seen and len(seen) < max_panels:
            seen.append(r["query"])
            yield b, r


def with_paths(rgb, row, unit):
    """A plan panel: ``rgb`` ((H, W, 3) uint8 lattice) enlarged to about 256 px, the row's
    optimal path in blue and its read path in red (polylines in map cells, ``unit`` lattice px
    per cell); the np.ndarray image."""
    h, w = rgb.shape[:2]
    scale = max(1, 256 // max(h, w))
    im = Image.fromarray(rgb).resize((w * scale, h * scale), Image.NEAREST)
    d = ImageDraw.Draw(im)
    for key, colour in (("optimal_path", (80, 140, 255)), ("path", (255, 60, 60))):
        if row[key] is not None and len(row[key]) > 1:
            poly = np.asarray(row[key], float) * unit   # map cells -> px
            d.line([(float(x) * scale, float(y) * scale) for x, y in poly], fill=colour, width=max(1, scale))
    return np.asarray(im)
