"""Small arenas shared by the test suite, the notebooks' smoke mode and the experiments
(after ``jumanji.testing``): the library's own fixtures, so nothing imports from ``tests``
or ``experiments``."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from PIL import Image
import numpy as np

from .model.arena import HABITABLE, SOURCE, WALL
from .model.state import Agents

# Grey levels of the PNG palette (arena.classify): habitable, wall, source.
GREY_HABITABLE, GREY_WALL, GREY_SOURCE = 0, 100, 255


def small_kind(h=40, w=56, pillar=True) -> np.ndarray:
    """(h, w) kind codes: a walled room, optionally a wall pillar between two 3x3 sources."""
    k = np.full((h, w), WALL, np.uint8)
    k[3:h - 3, 3:w - 3] = HABITABLE
    if pillar:
        k[h // 3:h - 3, w // 2 - 2:w // 2 + 2] = WALL
    k[h // 2 - 1:h // 2 + 2, 6:9] = SOURCE
    k[h // 2 - 1:h // 2 + 2, w - 9:w - 6] = SOURCE
    return k


def tiny_room(folder, population=600, name="tiny") -> Path:
    """Write a 44x30 two-source room PNG with its sidecar into ``folder``; returns the PNG."""
    folder = Path(folder)
    g = np.full((30, 44), GREY_WALL, np.uint8)
    g[2:-2, 2:-2] = GREY_HABITABLE
    g[14:16, 5:7] = GREY_SOURCE
    g[14:16, 37:39] = GREY_SOURCE
    Image.fromarray(g).save(folder / f"{name}.png")
    (folder / f"{name}.toml").write_text(f"[arena]\npopulation = {population}\n")
    return folder / f"{name}.png"


def invariant_violations(state, passable) -> list[str]:
    """What is wrong with a (possibly batched) State, as lines; empty when nothing is.

    Checked per run, on the host: every live agent on the lattice and on a passable cell, one
    agent per cell, occupancy equal to the live agents' cells, a finite trail, live ids distinct
    and below ``next_id``, the overflow count non-negative, and ``moved`` only for the living."""
    alive = np.asarray(state.agents.alive)
    pos = np.asarray(state.agents.pos)
    occ = np.asarray(state.occ)
    trail = np.asarray(state.trail)
    ids = np.asarray(state.agents.ids)
    next_id = np.broadcast_to(np.asarray(state.next_id), alive.shape[:-1])
    overflow = np.broadcast_to(np.asarray(state.overflow), alive.shape[:-1])
    moved = np.asarray(state.agents.moved)
    passable = np.asarray(passable)
    h, w = occ.shape[-2:]
    lead = alive.shape[:-1]
    bad = []
    for b in np.ndindex(*lead):
        where = f"run {b[0]}" if b else "run"
        a = alive[b]
        c = np.floor(pos[b][:, a]).astype(np.int64)
        if not ((c[0] >= 0) & (c[0] < w) & (c[1] >= 0) & (c[1] < h)).all():
            bad.append(f"{where}: an agent off the lattice")
            continue
        flat = c[1] * w + c[0]
        if np.unique(flat).size != flat.size:
            bad.append(f"{where}: two agents share a cell")
        if not passable.reshape(-1)[flat].all():
            bad.append(f"{where}: an agent on an impassable cell")
        grid = np.zeros(h * w, bool)
        grid[flat] = True
        if not np.array_equal(grid.reshape(h, w), occ[b]):
            bad.append(f"{where}: occupancy differs from the agents' cells")
        if not np.isfinite(trail[b]).all():
            bad.append(f"{where}: non-finite trail")
        live_ids = ids[b][a]
        if np.unique(live_ids).size != live_ids.size or (live_ids.size and live_ids.max() >= next_id[b]):
            bad.append(f"{where}: live ids repeat or reach next_id")
        if overflow[b] < 0:
            bad.append(f"{where}: negative overflow count")
        if moved[b][~a].any():
            bad.append(f"{where}: a dead slot marked as moved")
    return bad


def state_field(state, name):
    """A State's field by name, the agents' fields (pos, heading, ids, alive, moved) included."""
    agent_fields = {f.name for f in dataclasses.fields(Agents)}
    return getattr(state.agents if name in agent_fields else state, name)


def two_source_arena(h=60, w=100):
    """A walled 60 x 100 room with two 3 x 3 sources on its middle row, centres 79 px apart
    (the band tests of the statistics and the tuning objective)."""
    from .model.arena import arena_from_masks
    k = np.full((h, w), HABITABLE, np.uint8)
    k[:2, :] = k[-2:, :] = WALL
    k[:, :2] = k[:, -2:] = WALL
    k[29:32, 9:12] = SOURCE
    k[29:32, 88:91] = SOURCE
    return arena_from_masks(k, population=100)
