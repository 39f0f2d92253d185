"""Loss terms (the ``regularizer`` slot): the photometric term and the geometric regularizers of
LighthouseGS §3.2 / PAPER_FACTS §4, and GeoGaussian's plane terms. A method lists the terms it uses, each with its weight."""

from lhgs.regularizer import (  # noqa: F401  (import registers the entries)
    coplanarity, depth_normal, flatness, normal_consistency, normal_cos, normal_smooth, photometric,
)
