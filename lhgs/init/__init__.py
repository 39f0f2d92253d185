"""Initializations: the point sets a Gaussian model starts from.

``scaffold/`` holds the plane scaffold, ``sfm/`` the feature-based inits (ARKit+COLMAP,
spherical SfM); what they share (the result type, cache, PLY, quality, the robust-fit and
compiled numerics helpers, voxel downsampling, Gaussians from points) stays here. Importing
this package registers every ``init`` entry (``lhgs.registry.entries("init")``).
"""

from lhgs.init import random_box  # noqa: F401  (import registers the entries)
from lhgs.init.scaffold import assembly  # noqa: F401
from lhgs.init.sfm import arkit_colmap, spherical_sfm  # noqa: F401
