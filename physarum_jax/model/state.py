"""Model state and arena geometry as pytrees."""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from . import chemotaxis
from .params import Params


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Geometry:
    """Per-arena constants, built once outside jit from an :class:`Arena`."""

    passable: jax.Array       # (H, W) bool: an agent may stand here
    coverable: jax.Array      # (H, W) bool: initial blob cells
    wall_edge: jax.Array      # (H, W) float32: 1 at repellent sites, the wall px within
                              # Static.wall_depth (Chebyshev px) of a passable px
    obstacle: jax.Array       # (H, W) bool: exposure-mode obstacle px
    obstacle_label: jax.Array  # (H, W) int32: 1-based label of each exposure-mode obstacle (its
                               # 8-connected component), 0 elsewhere (Static.exposure_unit)
    absorbing: jax.Array      # (H, W) bool: wall px joined (8-connected) to the lattice edge, where
                              # Params.wall_absorption acts; wall islands are not
                              # (sources are data of the run: Params.source_labels)
    room: jax.Array           # (H, W) float32, fraction: passable px in the adaptation window
                              # (Static.adapt_window) round each px over the window's px; 1 in
                              # open space (Params.adapt_free_share)


def wall_sites(wall, depth=1):
    """(H, W) bool: wall px within ``depth`` (Chebyshev) px of a non-wall px."""
    return wall & ndimage.binary_dilation(~wall, structure=np.ones((3, 3), bool), iterations=depth)


def border_walls(wall):
    """(H, W) bool: the wall px 8-connected to a wall px on the lattice's edge."""
    lab, _ = ndimage.label(wall, structure=np.ones((3, 3), bool))
    rim = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    return np.isin(lab, rim[rim > 0])


def obstacle_box(obstacle) -> tuple:
    """(y0, y1, x0, x1), half-open, of the True px of an (H, W) mask; () if there are none."""
    ys, xs = np.nonzero(np.asarray(obstacle))
    if ys.size == 0:
        return ()
    return (int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1)


def window_counts(mask, k: int) -> np.ndarray:
    """(H, W) int64: how many px of the boolean (H, W) ``mask`` lie in the k x k window centred
    on each px (off the lattice counts as False), by a summed-area table."""
    p = np.pad(np.asarray(mask, np.int64), k // 2)
    s = np.pad(p.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    h, w = np.shape(mask)
    return s[k:k + h, k:k + w] - s[:h, k:k + w] - s[k:k + h, :w] + s[:h, :w]


def window_room(passable, k):
    """(H, W) float32: the share of the k x k window round each px that is passable (px off the
    lattice are not), in float32 exactly as counts / k**2."""
    return (window_counts(passable, k).astype(np.float32) / np.float32(k * k)).astype(np.float32)


def make_geometry(arena, wall_depth=1, adapt_window=9) -> Geometry:
    wall = arena.wall
    edge = wall_sites(wall, wall_depth)
    return Geometry(
        passable=jnp.asarray(~wall),
        coverable=jnp.asarray(arena.coverable),
        wall_edge=jnp.asarray(edge, jnp.float32),
        obstacle=jnp.asarray(arena.obstacle),
        obstacle_label=jnp.asarray(ndimage.label(arena.obstacle, structure=np.ones((3, 3), bool))[0], jnp.int32),
        absorbing=jnp.asarray(border_walls(wall)),
        room=jnp.asarray(window_room(~wall, adapt_window)),
    )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Agents:
    """The C agent slots, live and dead.  Under vmap every field gains a leading batch axis."""

    pos: jax.Array       # (2, C) float32 lattice px: row 0 x (column), row 1 y (row); cell = floor
    heading: jax.Array   # (2, C) float32 unit vectors (dx, dy); dead slots hold junk in both
    ids: jax.Array       # (C,) uint32 persistent agent id (< rng.ID_LIMIT), the key of all its
                         # random numbers; distinct among live agents; dead slots hold junk
    alive: jax.Array     # (C,) bool
    moved: jax.Array     # (C,) bool: moved in the last motor stage (live agents only)

    def replace(self, **kw) -> "Agents":
        return dataclasses.replace(self, **kw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """One simulation.  Under vmap every field gains a leading batch axis except ``t``."""

    agents: Agents
    occ: jax.Array       # (H, W) bool occupancy (one agent per cell at most)
    trail: jax.Array     # (H, W) float32 chemoattractant, units
    t: jax.Array         # () int32 steps completed
    overflow: jax.Array  # () int32 children lost for want of a free slot
    next_id: jax.Array   # () uint32 id of the next child (ids are given in birth order)
    params: Params

    def replace(self, **kw) -> "State":
        return dataclasses.replace(self, **kw)

    @property
    def population(self):
        return jnp.sum(self.agents.alive, axis=-1)


def dead_heading(n, xp=jnp):
    """(2, n) float32 heading of empty slots (``xp``: jnp or numpy): +x, a unit vector, so that
    their junk stays finite."""
    return xp.stack([xp.ones(n, xp.float32), xp.zeros(n, xp.float32)])


def init_state(key, geom: Geometry, static, params: Params, population: int) -> State:
    """Scatter ``population`` agents over distinct coverable cells with random headings.  In
    grow mode (``static.chemotaxis_source``) the coverable cells are the start's (source 1,
    a run's data), and where it has fewer than ``population`` the rest of the slots stay dead."""
    h, w = static.height, static.width
    cap = static.capacity
    k_cells, k_off, k_head = jax.random.split(key, 3)
    flat = chemotaxis.mode_of(static.chemotaxis_source).seeded_cells(params.source_labels, geom).reshape(-1)
    # Random distinct cells: the `population` highest random scores among coverable cells.
    score = jnp.where(flat, jax.random.uniform(k_cells, (h * w,)), -1.0)
    top, cells = jax.lax.top_k(score, population)
    xy = jnp.stack([cells % w, cells // w]).astype(jnp.float32)
    xy = xy + jax.random.uniform(k_off, xy.shape, maxval=0.999)
    pos = jnp.zeros((2, cap), jnp.float32).at[:, :population].set(xy)
    angle = jax.random.uniform(k_head, (population,), maxval=2 * jnp.pi)
    # Padded with dead slots heading +x: nothing about the initial blob depends on the capacity.
    heading = dead_heading(cap).at[:, :population].set(jnp.stack([jnp.cos(angle), jnp.sin(angle)]))
    # Where fewer cells than ``population`` can be seeded (a start disc), the rest stay dead.
    placed = top >= 0
    alive = (jnp.arange(cap) < population).at[:population].set(placed)
    cells = jnp.where(placed, cells, h * w)
    pos = jnp.where(alive, pos, 0.0)
    occ = jnp.zeros(h * w, bool).at[cells].set(True, mode="drop").reshape(h, w)
    agents = Agents(pos=pos, heading=heading, ids=jnp.arange(cap, dtype=jnp.uint32), alive=alive,
                    moved=jnp.zeros(cap, bool))
    return State(agents=agents, occ=occ, trail=jnp.zeros((h, w), jnp.float32), t=jnp.int32(0),
                 overflow=jnp.int32(0), next_id=jnp.uint32(population), params=params)
