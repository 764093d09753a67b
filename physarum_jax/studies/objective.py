"""The tuning objective: one score per final frame, lower is better, callable inside jit/vmap.

The score is smooth where a tuner needs a direction, and honest: a blob that has not thinned
into a network never scores better than one that has.  Three classes, in this order:

1. **A path** (the readout's thin network joins the sources, ``stats.native.headline``):
   the octile ratio, clipped at ``1 + penalty``.
2. **A thin blob that does not join the sources** (a broken band, a blob that lost a source,
   an extinct blob): ``1 + penalty + 0.25``.
3. **A blob that has not thinned**: ``1 + penalty + 0.5 + 0.5 * thickness``, where
   ``thickness = 1 - exp(-excess)`` and ``excess`` adds up, in log units, how far the band
   width, the spread and the cover lie above the readout's thresholds (``stats.thresholds``).
   They are read on the component that joins the sources where there is one, else on the
   whole blob.  So a filled blob scores near ``2 + penalty``, and thinning lowers its score
   smoothly until it joins class 1 or 2.
"""
from __future__ import annotations

import jax.numpy as jnp

from ..stats import native
from ..stats.thresholds import MAX_COVER, MAX_SPREAD, THIN_WIDTH

BROKEN = 0.25   # ours: class 2's offset above 1 + penalty
UNTHINNED = 0.5  # ours: class 3's offset; its thickness term adds at most another 0.5


def make_objective(arena, penalty=1.0, pair=(0, 1)):
    """``f(occ) -> dict``: ``objective`` (float32 scalar, lower is better), ``path_found``,
    ``octile_ratio``, ``thickness`` and ``excess``, for frames ``occ`` ((H, W) uint8) of ``arena``."""
    headline = native.make_headline(arena, pair)
    fs = jnp.asarray(arena.free_space)
    src = jnp.asarray(arena.sources)
    free_area = jnp.sum(fs | (src > 0)).astype(jnp.float32)
    cap = jnp.float32(1.0 + penalty)

    def f(occ):
        h = headline(occ)
        mask = native.blob_mask(occ, fs, src)
        area = jnp.sum(mask).astype(jnp.float32)
        whole_width = native.band_width(native.inner_distance(mask), mask)
        whole_spread = area / h["optimal_octile"]
        width = jnp.where(h["connected"], h["width"], whole_width)
        spread = jnp.where(h["connected"], h["spread"], whole_spread)
        cover = jnp.where(h["connected"], h["cover"], area / free_area)
        excess = (_over(width, THIN_WIDTH) + _over(spread, MAX_SPREAD) + _over(cover, MAX_COVER))
        thickness = 1.0 - jnp.exp(-excess)
        score = jnp.where(h["path_found"], jnp.minimum(h["octile_ratio"], cap),
                          jnp.where(excess <= 0, cap + BROKEN, cap + UNTHINNED + 0.5 * thickness))
        return {"objective": score.astype(jnp.float32), "path_found": h["path_found"],
                "octile_ratio": h["octile_ratio"], "thickness": thickness, "excess": excess}

    return f


def _over(value, limit):
    """How far ``value`` lies above ``limit``, in log units (0 at or below it, inf stays inf)."""
    return jnp.maximum(jnp.log(jnp.maximum(value, 1e-9) / limit), 0.0)
