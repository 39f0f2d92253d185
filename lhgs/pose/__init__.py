"""Per-frame pose correction (the ``pose`` slot): ``residual`` (LighthouseGS §3.3) and ``off``.

Each entry is a per-frame correction (``lhgs.context.correction``): it builds the correction
of F frames and its optimiser, the protocol pose and tone share."""

from lhgs.pose import off, residual  # noqa: F401  (import registers the entries)
