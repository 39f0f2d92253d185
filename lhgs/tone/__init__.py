"""Per-frame colour correction (the ``tone`` slot): ``affine`` (LighthouseGS §3.3) and ``off``."""

from lhgs.tone import affine, off  # noqa: F401  (import registers the entries)
