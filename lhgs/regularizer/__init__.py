"""Loss terms (the ``regularizer`` slot): the photometric term and the geometric regularizers of
LighthouseGS §3.2 / PAPER_FACTS §4. A method lists the terms it uses, each with its weight."""

from lhgs.regularizer import depth_normal, flatness, normal_cos, normal_smooth, photometric  # noqa: F401
