"""The built-in synthetic indoor benchmark: procedural rooms, a lighthouse camera sweep
with phone-like effects (auto-exposure, pose drift, imperfect monocular priors) and exact
ground truth, written as capture folders.

Python entry points: ``SCENES`` (name -> scene builder), ``generate(name, out_dir,
config)``, ``SynthConfig`` (``SynthConfig.ideal()`` switches every effect off), and the
ray caster ``render_view(scene, c2w_gl, intrinsics)`` with ``box_room()`` for analytic
tests.
"""

from lhgs.synth.config import DepthPriorConfig, DriftConfig, ExposureConfig, NormalPriorConfig, SweepConfig, SynthConfig
from lhgs.synth.generate import generate, resolve_scene
from lhgs.synth.phone.sweep import phone_intrinsics, sweep_poses
from lhgs.synth.render import ViewRender, render_view
from lhgs.synth.room.scene import Scene
from lhgs.synth.room.scenes import SCENES, box_room

__all__ = [
    "SCENES",
    "DepthPriorConfig",
    "DriftConfig",
    "ExposureConfig",
    "NormalPriorConfig",
    "Scene",
    "SweepConfig",
    "SynthConfig",
    "ViewRender",
    "box_room",
    "generate",
    "phone_intrinsics",
    "render_view",
    "resolve_scene",
    "sweep_poses",
]
