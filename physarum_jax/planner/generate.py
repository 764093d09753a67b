"""Seeded arena generator: arenas nobody drew by hand, for training and test sets.

``generate(kind, seed)`` returns an (H, W) uint8 kind-code array (arena.HABITABLE, WALL,
OBSTACLE, SOURCE) with a wall margin, and two source discs far apart in free space:

- ``rooms``: two or three rooms side by side, separated by walls with one or two doors each;
- ``pillars``: an open arena with wall pillars (rectangles and discs) between the sources;
- ``corridors``: a network of straight corridors 8-40 px wide carved out of wall;
- ``obstacles``: an open arena with a field of small obstacles (exposure mode, as Fig. 7);
- ``maze``: a perfect maze (one route between any two cells) of corridors 14-30 px wide
  behind walls 1-3 px thick, the geometry where sensors 7 px ahead read across a wall;
- ``loops``: a maze with loops: a perfect maze of corridors 14-24 px wide behind walls 4-10
  px thick, with 2-5 walls between neighbouring cells knocked out, so that two routes or more
  join the sources (route choice: Nakagaki et al., Nature 407, 2000);
- ``doors``: two or three rooms side by side whose walls each have two or three doors;
- ``roomgrid``: a grid of small square rooms (6-12 px) behind walls 1-2 px thick, with doors
  1-3 px wide: a spanning tree of doors joins every room, and each other wall has a door with
  a probability drawn for the map (0.4-0.9), as Moving AI's room maps (Sturtevant, IEEE TCIAIG
  4(2), 2012) are drawn, where rooms are barely larger than the 9 x 9 adaptation window;
- ``blocks``: a street map: rectangular blocks 20-100 px on a side between streets 8-40 px
  wide (some split by an alley, some left open as squares); a block may touch the border.
- ``city``: an old-town map: buildings scattered over open ground at one street angle of the
  map (some turned) and one size for the map, as solid slabs, rows of houses or perimeter
  blocks round a courtyard, with gaps down to 4 px between them; most ground stays open.
- ``random``: open ground with single wall px blocked at random, each with a probability drawn
  for the map (0.08-0.25), as Moving AI's random maps are drawn: every 9 x 9 window holds
  some wall, so a window rarely has room for more agents than ``removal_max``.

Every random choice comes from ``numpy.random.default_rng(seed)``, so (kind, seed, shape)
fixes the arena.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..model.arena import HABITABLE, OBSTACLE, SOURCE, WALL, arena_from_masks

KINDS = ("rooms", "pillars", "corridors", "obstacles", "maze", "loops", "doors", "roomgrid", "blocks", "city",
         "random")
MARGIN = 8          # wall px around the arena
SOURCE_RADIUS = 3   # px


def _disc(shape, cx, cy, r):
    yy, xx = np.ogrid[:shape[0], :shape[1]]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def _rooms(rng, h, w, doors=(1, 3)):
    k = np.full((h, w), HABITABLE, np.uint8)
    n = int(rng.integers(2, 4))
    xs = np.linspace(MARGIN, w - MARGIN, n + 1)[1:-1] + rng.integers(-w // 12, w // 12 + 1, n - 1)
    for x in xs.astype(int):
        t = int(rng.integers(4, 11))
        k[:, x - t // 2:x + (t + 1) // 2] = WALL
        for _ in range(int(rng.integers(*doors))):
            dw = int(rng.integers(8, 41))
            y0 = int(rng.integers(MARGIN, h - MARGIN - dw))
            k[y0:y0 + dw, x - t // 2:x + (t + 1) // 2] = HABITABLE
    return k


def _pillars(rng, h, w):
    k = np.full((h, w), HABITABLE, np.uint8)
    for _ in range(int(rng.integers(3, 8))):
        cx, cy = int(rng.integers(w // 5, 4 * w // 5)), int(rng.integers(MARGIN + 8, h - MARGIN - 8))
        if rng.random() < 0.5:
            k[_disc((h, w), cx, cy, int(rng.integers(6, 20)))] = WALL
        else:
            a, b = int(rng.integers(4, 16)), int(rng.integers(10, 40))
            a, b = (a, b) if rng.random() < 0.5 else (b, a)
            k[max(cy - b, 0):cy + b, max(cx - a, 0):cx + a] = WALL
    return k


def _corridors(rng, h, w):
    k = np.full((h, w), WALL, np.uint8)
    # A random tree of axis-parallel corridors joining random waypoints.
    pts = [(int(rng.integers(MARGIN + 20, w - MARGIN - 20)), int(rng.integers(MARGIN + 20, h - MARGIN - 20)))
           for _ in range(int(rng.integers(4, 8)))]
    pts.sort()
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:]):
        cw = int(rng.integers(8, 41))
        r = cw // 2
        xm = x1 if rng.random() < 0.5 else x0
        ym = y0 if xm == x1 else y1
        for (ax, ay), (bx, by) in (((x0, y0), (xm, ym)), ((xm, ym), (x1, y1))):
            k[max(min(ay, by) - r, 0):max(ay, by) + r + 1, max(min(ax, bx) - r, 0):max(ax, bx) + r + 1] = HABITABLE
    return k


def _obstacles(rng, h, w):
    k = np.full((h, w), HABITABLE, np.uint8)
    for _ in range(int(rng.integers(20, 45))):
        cx, cy = int(rng.integers(w // 6, 5 * w // 6)), int(rng.integers(MARGIN, h - MARGIN))
        k[_disc((h, w), cx, cy, int(rng.integers(3, 8)))] = OBSTACLE
    return k


def _doors(rng, h, w):
    return _rooms(rng, h, w, doors=(2, 4))


def _spanning_tree(rng, ny, nx, on_open):
    """The walls (i, j, di, dj) between cell (i, j) and (i + di, j + dj), di + dj = 1, that a
    randomised depth-first search from a random cell opens to join all ny x nx cells;
    ``on_open(*wall)`` is called as each opens (it may draw from ``rng`` too)."""
    seen = np.zeros((ny, nx), bool)
    stack = [(int(rng.integers(ny)), int(rng.integers(nx)))]
    seen[stack[0]] = True
    tree = []
    while stack:
        i, j = stack[-1]
        nxt = [(di, dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
               if 0 <= i + di < ny and 0 <= j + dj < nx and not seen[i + di, j + dj]]
        if not nxt:
            stack.pop()
            continue
        di, dj = nxt[int(rng.integers(len(nxt)))]
        tree.append((i, j, di, dj) if di > 0 or dj > 0 else (i + di, j + dj, -di, -dj))
        on_open(*tree[-1])
        seen[i + di, j + dj] = True
        stack.append((i + di, j + dj))
    return tree


def _roomgrid(rng, h, w):
    """Rooms of side s behind walls t thick; the doors: a random spanning tree (depth-first),
    then every other wall with probability p, each door dw px wide at a random place."""
    s, t = int(rng.integers(6, 13)), int(rng.integers(1, 3))
    dw, p = int(rng.integers(1, 4)), float(rng.uniform(0.4, 0.9))
    pitch = s + t
    nx, ny = (w - 2 * MARGIN - t) // pitch, (h - 2 * MARGIN - t) // pitch
    k = np.full((h, w), WALL, np.uint8)
    x0, y0 = (w - nx * pitch - t) // 2 + t, (h - ny * pitch - t) // 2 + t
    for i in range(ny):
        for j in range(nx):
            k[y0 + i * pitch:y0 + i * pitch + s, x0 + j * pitch:x0 + j * pitch + s] = HABITABLE

    def door(i, j, di, dj):   # in the wall between room (i, j) and room (i + di, j + dj), di + dj = 1
        o = int(rng.integers(0, s - dw + 1))
        ys, xs = y0 + i * pitch, x0 + j * pitch
        if di:
            k[ys + s:ys + s + t, xs + o:xs + o + dw] = HABITABLE
        else:
            k[ys + o:ys + o + dw, xs + s:xs + s + t] = HABITABLE

    tree = _spanning_tree(rng, ny, nx, door)
    walls = {(i, j, di, dj) for i in range(ny) for j in range(nx) for di, dj in ((1, 0), (0, 1))
             if i + di < ny and j + dj < nx} - set(tree)
    for wall in sorted(walls):
        if rng.random() < p:
            door(*wall)
    return k


def _loops(rng, h, w):
    cw, t = int(rng.integers(14, 25)), int(rng.integers(4, 11))
    return _maze(rng, h, w, cw, t, knock=int(rng.integers(2, 6)))


def _maze(rng, h, w, cw=None, t=None, knock=0):
    """Cells of pitch cw + t on a grid, carved by a randomised depth-first search; then
    ``knock`` walls between neighbouring cells not yet joined are knocked out (loops)."""
    if cw is None:
        cw, t = int(rng.integers(14, 31)), int(rng.integers(1, 4))
    pitch = cw + t
    nx, ny = (w - 2 * MARGIN - t) // pitch, (h - 2 * MARGIN - t) // pitch
    k = np.full((h, w), WALL, np.uint8)
    x0, y0 = (w - nx * pitch - t) // 2 + t, (h - ny * pitch - t) // 2 + t   # the maze centred

    def carve(i, j, di=0, dj=0):   # cell (i, j), and the passage towards (i + di, j + dj)
        ys, xs = y0 + i * pitch, x0 + j * pitch
        k[ys:ys + cw, xs:xs + cw] = HABITABLE
        if di or dj:
            k[ys + di * cw:ys + di * cw + (t if di else cw), xs + dj * cw:xs + dj * cw + (t if dj else cw)] = HABITABLE

    for i in range(ny):
        for j in range(nx):
            carve(i, j)
    _spanning_tree(rng, ny, nx, carve)   # the passages between them
    if not knock:
        return k
    # The walls still standing between neighbouring cells: (i, j, di, dj) towards +i or +j.
    closed = [(i, j, di, dj) for i in range(ny) for j in range(nx) for di, dj in ((1, 0), (0, 1))
              if i + di < ny and j + dj < nx
              and k[y0 + i * pitch + di * cw, x0 + j * pitch + dj * cw] == WALL]
    for c in rng.permutation(len(closed))[:knock]:
        carve(*closed[c])
    return k


def _spans(rng, n):
    """[(start, end)] of the blocks along an axis of n px: block and street lengths drawn in
    turn from the margin on, the first street 0-40 px (a block may touch the border wall)."""
    out, x = [], MARGIN + int(rng.integers(0, 41))
    while True:
        b = int(rng.integers(20, 101))
        if x + b > n - MARGIN:
            return out
        out.append((x, x + b))
        x += b + int(rng.integers(8, 41))


def _blocks(rng, h, w):
    """A grid of blocks, each shrunk by 0-6 px a side (streets of varying width), 15 % left
    open, 20 % split in two by an alley 8-20 px wide."""
    k = np.full((h, w), HABITABLE, np.uint8)
    cols = _spans(rng, w)
    for y0, y1 in _spans(rng, h):
        for x0, x1 in cols:
            if rng.random() < 0.15:
                continue
            a, b, c, d = (int(v) for v in rng.integers(0, 7, 4))
            ya, yb, xa, xb = y0 + a, y1 - b, x0 + c, x1 - d
            k[ya:yb, xa:xb] = WALL
            if rng.random() < 0.2:
                g = int(rng.integers(8, 21))
                if rng.random() < 0.5 and yb - ya > g + 10:
                    m = int(rng.integers(ya + 5, yb - g - 4))
                    k[m:m + g, xa:xb] = HABITABLE
                elif xb - xa > g + 10:
                    m = int(rng.integers(xa + 5, xb - g - 4))
                    k[ya:yb, m:m + g] = HABITABLE
    # Slits under 8 px (between a shrunk block and the border, or past the last block) become
    # wall, so no street is narrower than 8 px: free space is a union of 8 x 8 squares.
    free = k == HABITABLE
    k[free & ~ndimage.binary_opening(free, np.ones((8, 8), bool))] = WALL
    return k


def _rotated_rect(shape, cx, cy, a, b, theta):
    """(H, W) bool: the rectangle of half-sides a (along theta) and b about (cx, cy)."""
    yy, xx = np.ogrid[:shape[0], :shape[1]]
    c, s = np.cos(theta), np.sin(theta)
    u, v = (xx - cx) * c + (yy - cy) * s, -(xx - cx) * s + (yy - cy) * c
    return (np.abs(u) <= a) & (np.abs(v) <= b)


def _city(rng, h, w):
    """Buildings placed at random until 15-25 % of the ground is built, at a street angle for
    the map (30 % turned at random) and a size factor f in [0.5, 1] for the map: 35 % solid
    slabs (8-30 x 12-90 px times f), 40 % rows of 3-6 houses (10-30 px times f) 4-10 px apart,
    25 % perimeter blocks (walls 8-14 px round a courtyard, 40 % with a gateway).  Gaps under
    4 px are filled."""
    k = np.full((h, w), HABITABLE, np.uint8)
    street, f = rng.uniform(0, np.pi / 2), rng.uniform(0.5, 1.0)
    target = rng.uniform(0.15, 0.25)
    for _ in range(2000):
        if (k == WALL).mean() >= target:
            break
        theta = street if rng.random() < 0.7 else rng.uniform(0, np.pi)
        theta += rng.uniform(-0.05, 0.05)
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        r = rng.random()
        if r < 0.35:
            k[_rotated_rect((h, w), cx, cy, f * rng.uniform(6, 45), f * rng.uniform(4, 15), theta)] = WALL
        elif r < 0.75:
            n, a, b, gap = int(rng.integers(3, 7)), f * rng.uniform(5, 15), f * rng.uniform(5, 14), rng.uniform(4, 10)
            for i in range(n):
                off = (i - (n - 1) / 2) * (2 * a + gap)
                k[_rotated_rect((h, w), cx + off * np.cos(theta), cy + off * np.sin(theta), a, b, theta)] = WALL
        else:
            a, b, t = f * rng.uniform(25, 60), f * rng.uniform(20, 45), rng.uniform(8, 14)
            ring = (_rotated_rect((h, w), cx, cy, a, b, theta)
                    & ~_rotated_rect((h, w), cx, cy, a - t, b - t, theta))
            if rng.random() < 0.4:   # a gateway through one long side
                g = rng.uniform(6, 12)
                gate = _rotated_rect((h, w), cx - (b - t / 2) * np.sin(theta), cy + (b - t / 2) * np.cos(theta),
                                     g / 2, t, theta)
                ring &= ~gate
            k[ring] = WALL
    k[:MARGIN], k[-MARGIN:], k[:, :MARGIN], k[:, -MARGIN:] = WALL, WALL, WALL, WALL   # slits at the margin too
    free = k == HABITABLE
    k[free & ~ndimage.binary_opening(free, np.ones((4, 4), bool))] = WALL
    return k


def _random(rng, h, w):
    k = np.full((h, w), HABITABLE, np.uint8)
    k[rng.random((h, w)) < rng.uniform(0.08, 0.25)] = WALL
    return k


_DRAW = {"random": _random, "rooms": _rooms, "pillars": _pillars, "corridors": _corridors,
         "obstacles": _obstacles, "maze": _maze, "loops": _loops, "doors": _doors,
         "roomgrid": _roomgrid, "blocks": _blocks, "city": _city}


def generate(kind: str, seed: int, shape=(160, 240)) -> np.ndarray:
    """(H, W) uint8 kind codes of a ``kind`` arena drawn with ``seed``; see the module doc."""
    if kind not in _DRAW:
        raise ValueError(f"unknown arena kind {kind!r}; known: {', '.join(KINDS)}")
    h, w = shape
    rng = np.random.default_rng(seed)
    k = _DRAW[kind](rng, h, w)
    k[:MARGIN], k[-MARGIN:], k[:, :MARGIN], k[:, -MARGIN:] = WALL, WALL, WALL, WALL
    # Keep the largest 4-connected free region; the sources go to its far ends.
    free = k == HABITABLE
    lab, n = ndimage.label(free)
    if n == 0:
        raise ValueError(f"{kind} arena with seed {seed} has no free space")
    big = lab == (np.argmax(np.bincount(lab.ravel())[1:]) + 1)
    k[free & ~big] = WALL
    # Source discs must fit in free space: erode by the radius, then take the points furthest
    # left and right (ties broken at random).
    room = ndimage.binary_erosion(big, np.ones((2 * SOURCE_RADIUS + 1,) * 2, bool))
    ys, xs = np.nonzero(room if room.any() else big)
    order = np.lexsort((rng.random(xs.size), xs))
    for i in (order[0], order[-1]):
        k[_disc((h, w), xs[i], ys[i], SOURCE_RADIUS) & big] = SOURCE
    if ndimage.label(k == SOURCE, structure=np.ones((3, 3), bool))[1] != 2:
        raise ValueError(f"{kind} arena with seed {seed} at {shape} leaves no room for two separate sources")
    return k


def generated_arena(kind: str, seed: int, shape=(160, 240), **kw):
    """:func:`generate` as an :class:`~physarum_jax.model.arena.Arena` (``kw``: population, density,
    obstacle_mode, coverage).  Obstacle fields default to exposure mode, the rest to solid."""
    k = generate(kind, seed, shape)
    kw.setdefault("obstacle_mode", "exposure" if kind == "obstacles" else "solid")
    return arena_from_masks(k, f"generated:{kind}:{seed}", **kw)
