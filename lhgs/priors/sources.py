"""The prior sources `lhgs priors` offers, apart from their code so that the command line lists
them without importing any model."""

DEPTH_SOURCES = ("depth_anything_v2", "lidar", "none")
NORMAL_SOURCES = ("from_depth", "none")
