"""Densification and pruning strategies (the ``strategy`` slot), gsplat's Strategy shape:
hyperparameters in a config dataclass, running state in a separate dict from
``initialize_state``, and two hooks around backward that take the step context.

Entries: ``adc`` (3DGS adaptive density control), ``stable`` (ADC plus LighthouseGS's stable
pruning), ``geometric`` (ADC with GeoGaussian's tangent-plane clones), ``anchor`` (Scaffold-GS's
anchor growing and pruning, for the ``scaffold`` model) and ``off`` (a fixed set
of Gaussians). ``absgrad`` is a flag of ``adc`` and ``stable``.
"""

from lhgs.strategy import adc, anchor, geometric, off, stable  # noqa: F401  (import registers the entries)
