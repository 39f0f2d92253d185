"""Per-frame pose correction (the ``pose`` slot): ``residual`` (LighthouseGS §3.3) and ``off``."""

from lhgs.pose import off, residual  # noqa: F401  (import registers the entries)
