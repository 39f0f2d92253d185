"""Loss terms (the ``regularizer`` slot): the photometric term and the geometric regularizers of
LighthouseGS §3.2 / docs/paper.md §4, GeoGaussian's plane terms, DNGaussian's depth passes and
shape terms, and Scaffold-GS's volume term. A method lists the terms it uses, each with its weight."""

from lhgs.regularizer import (  # noqa: F401  (import registers the entries)
    coplanarity,
    depth_normal,
    dn_depth,
    dn_shape,
    flatness,
    normal_consistency,
    normal_cos,
    normal_smooth,
    photometric,
    volume,
)
