"""lhgs: an evaluation and ablation harness for LighthouseGS on one shared renderer."""

__version__ = "0.1.0"
