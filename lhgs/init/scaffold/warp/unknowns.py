"""The layout of one frame's unknowns in the joint warp alignment: its log scale, its shift (prior
units), its centre correction (x, y, z, world metres), then its warp nodes (log factors)."""

LOG_SCALE, SHIFT, CENTRE_START = 0, 1, 2
CENTRE = slice(CENTRE_START, CENTRE_START + 3)
HEAD = 5  # unknowns before the warp nodes
