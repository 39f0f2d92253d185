"""Per-frame colour correction (the ``tone`` slot): ``affine`` (LighthouseGS §3.3) and ``off``.

Each entry is a per-frame correction (``lhgs.context.correction``): it builds the correction
of F frames and its optimiser, the protocol pose and tone share."""

from lhgs.tone import affine, off  # noqa: F401  (import registers the entries)
