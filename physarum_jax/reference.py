"""A sequential NumPy reference of the model: agents updated one at a time in random order,
as in Jones's original implementation.  Used by tests and the benchmark to measure how far
the parallel claim drifts from sequential semantics; slow by design (a Python loop per agent).

It shares only the arena geometry with the JAX model.  Stimuli, diffusion and the rule
details (sensor clamping, own-cell moves, window counts including the agent) are written
again here, so the two implementations check each other.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .params import PAPER_DEFAULTS
from .state import wall_sites

_NB = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dx, dy) != (0, 0)]


class SequentialModel:
    def __init__(self, arena, seed, params: dict | None = None, wall_depth=1):
        self.p = {k: v[0] for k, v in PAPER_DEFAULTS.items()}
        self.p.update(arena.params)
        self.p.update(params or {})
        self.rng = np.random.default_rng(seed)
        self.h, self.w = arena.shape
        wall = arena.wall
        self.passable = ~wall
        self.wall_edge = wall_sites(wall, wall_depth)
        self.obstacle = arena.obstacle
        self.sources = arena.sources > 0
        cells = np.flatnonzero(arena.coverable)
        pick = self.rng.choice(cells, arena.population, replace=False)
        self.pos = np.stack([pick % self.w, pick // self.w], 1) + self.rng.uniform(0, 0.999, (len(pick), 2))
        self.heading = self.rng.uniform(0, 2 * np.pi, len(pick))
        self.moved = np.zeros(len(pick), bool)
        self.occ = np.zeros((self.h, self.w), bool)
        self.occ.flat[pick] = True
        self.trail = np.zeros((self.h, self.w))
        self.t = 0
        self.moves_tried = 0
        self.moves_made = 0

    def _count(self, k):
        return ndimage.uniform_filter(self.occ.astype(float), k, mode="constant") * k * k

    def _cell(self, x, y):
        return int(np.floor(x)), int(np.floor(y))

    def step(self):
        p = self.p
        s = self.t + 1
        self.trail[self.sources] += p["source_strength"]
        self.trail[self.wall_edge] += p["wall_strength"] * p["wall_factor"]
        if self.obstacle.any():
            cnt = np.rint(self._count(11))
            exposed = self.obstacle & (cnt <= p["exposure_threshold"])
            self.trail[self.obstacle] += np.where(exposed, p["obstacle_exposed"], p["obstacle_covered"])[self.obstacle] * p["obstacle_factor"]
        order = self.rng.permutation(len(self.pos))
        self.moved[:] = False
        for i in order:  # motor stage, one agent at a time
            x, y = self.pos[i]
            nx, ny = x + p["step_size"] * np.cos(self.heading[i]), y + p["step_size"] * np.sin(self.heading[i])
            cx, cy = self._cell(nx, ny)
            ox, oy = self._cell(x, y)
            self.moves_tried += 1
            same = (cx, cy) == (ox, oy)
            ok = 0 <= cx < self.w and 0 <= cy < self.h and self.passable[cy, cx] and (same or not self.occ[cy, cx])
            if not ok:
                self.heading[i] = self.rng.uniform(0, 2 * np.pi)
                continue
            self.occ[oy, ox] = False
            self.occ[cy, cx] = True
            self.pos[i] = nx, ny
            self.trail[cy, cx] += p["deposit"]
            self.moved[i] = True
            self.moves_made += 1
        sa, ra, so = np.deg2rad(p["sensor_angle"]), np.deg2rad(p["rotation_angle"]), p["sensor_offset"]
        for i in order:  # sensory stage
            x, y = self.pos[i]
            h = self.heading[i]
            fl, f, fr = (self._sense(x + so * np.cos(a), y + so * np.sin(a)) for a in (h - sa, h, h + sa))
            coin = -1 if self.rng.random() < 0.5 else 1
            if f > fl and f > fr:
                d = 0
            elif f < fl and f < fr:
                if self.rng.random() < p["random_side"]:
                    d = coin
                else:
                    d = -1 if fl > fr else (1 if fr > fl else coin)
            elif fl < fr:
                d = 1
            elif fr < fl:
                d = -1
            else:
                d = 0
            self.heading[i] = (h + d * ra) % (2 * np.pi)
        pad = np.pad(self.trail, 1, mode="symmetric")
        self.trail = ndimage.uniform_filter(pad, 3, mode="constant")[1:-1, 1:-1] * p["damping"]
        if s % p["division_interval"] == 0:
            self._divide()
        if s % p["removal_interval"] == 0:
            self._remove()
        self.t = s

    def _sense(self, x, y):
        cx = min(max(int(np.floor(x)), 0), self.w - 1)
        cy = min(max(int(np.floor(y)), 0), self.h - 1)
        return self.trail[cy, cx]

    def _window(self, cx, cy, r=4):
        return self.occ[max(cy - r, 0):cy + r + 1, max(cx - r, 0):cx + r + 1].sum()

    def _divide(self):
        p = self.p
        new_pos, new_head = [], []
        for i in self.rng.permutation(len(self.pos)):
            if not self.moved[i]:
                continue
            cx, cy = self._cell(*self.pos[i])
            if not p["division_min"] <= self._window(cx, cy) <= p["division_max"]:
                continue
            empty = [(cx + dx, cy + dy) for dx, dy in _NB
                     if 0 <= cx + dx < self.w and 0 <= cy + dy < self.h
                     and self.passable[cy + dy, cx + dx] and not self.occ[cy + dy, cx + dx]]
            if not empty:
                continue
            ex, ey = empty[self.rng.integers(len(empty))]
            self.occ[ey, ex] = True
            new_pos.append((ex + self.rng.random(), ey + self.rng.random()))
            new_head.append(self.rng.uniform(0, 2 * np.pi))
        if new_pos:
            self.pos = np.concatenate([self.pos, new_pos])
            self.heading = np.concatenate([self.heading, new_head])
            self.moved = np.concatenate([self.moved, np.zeros(len(new_pos), bool)])

    def _remove(self):
        p = self.p
        keep = np.ones(len(self.pos), bool)
        for i in self.rng.permutation(len(self.pos)):
            cx, cy = self._cell(*self.pos[i])
            if not p["removal_min"] <= self._window(cx, cy) <= p["removal_max"]:
                keep[i] = False
                self.occ[cy, cx] = False
        self.pos, self.heading, self.moved = self.pos[keep], self.heading[keep], self.moved[keep]

    @property
    def population(self):
        return len(self.pos)
