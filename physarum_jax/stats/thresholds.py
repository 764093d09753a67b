"""The readout's thresholds: when a blob holds a path, a single path, and has converged.
Shared by the host readout (metrics.py) and the in-jit one (native.py)."""

# Ours: a blob "holds a single path" when 95 % of its connecting component lies within this
# many px of that component's own shortest path (no filled arena, no pseudopodia) and it has
# no loop.  The paper's final bands are a few px wide.
SINGLE_PATH_RADIUS = 12.0

# Ours: a side branch (metrics.side_branches) is a piece of the connecting component beyond
# SINGLE_PATH_RADIUS of its path holding at least this many cells: a stub one px wide and a
# radius long; ragged band edges hold fewer.
BRANCH_MIN_AREA = 12

CONVERGED_TOL = 0.005   # converged: ratio changes by < 0.5 % for the rest of the run

# Ours: a blob holds a path only as a thin network: the mean band width of its connecting
# component (blob.band_width: from each cell's distance to the outside, so loops and branches
# a band wide pass, as in Fig. 6) is at most this many px.  A filled or barely shrunk blob
# scores about the arena's breadth.  The component also holds at most MAX_SPREAD px of area
# per px of the optimal path and at most MAX_COVER of the free space, which a blob filling
# an obstacle field or a small map (thin between the obstacles) fails.  Chosen on the
# training arenas (docs/accuracy.md, *How the readout's thresholds were chosen*).
THIN_WIDTH = 16.0
MAX_SPREAD = 40.0
MAX_COVER = 0.3
