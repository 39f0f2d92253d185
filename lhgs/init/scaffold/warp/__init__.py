"""The joint warp alignment of every frame's depth prior: a smooth per-frame warp, the pair and
flatness terms, and the layout of their unknowns."""
