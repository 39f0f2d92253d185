"""Initializations: the point sets a Gaussian model starts from.

Importing this package registers every ``init`` entry (``lhgs.registry.entries("init")``).
"""

from lhgs.init import plane_scaffold, random_box  # noqa: F401  (import registers the entries)
from lhgs.init import arkit_colmap, spherical_sfm  # noqa: F401  (registers entries)
