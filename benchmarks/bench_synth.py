"""Speed of the synthetic capture generator (pytest-benchmark).

Target: one default scene (48 frames at 160x120, 4 samples per pixel, every map written)
in at most 15 s on a 2-core CPU. Run: ``pytest benchmarks/bench_synth.py --benchmark-only``.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from lhgs.synth import SCENES, SweepConfig, SynthConfig, generate, phone_intrinsics, render_view, sweep_poses


@pytest.mark.parametrize("name", list(SCENES))
def test_generate_default_scene(benchmark, tmp_path, name):
    benchmark.pedantic(generate, args=(name, tmp_path, SynthConfig()), rounds=2, iterations=1)


def test_render_one_paper_size_frame(benchmark):
    """One 1024x1024 frame at 4 spp (the paper's resolution): time and peak traced memory."""
    scene = SCENES["living_room"]()
    c2w = sweep_poses(scene.sweep_centre_m, scene.sweep_radius_m, 8, SweepConfig(), np.random.default_rng(0))[1]
    intrinsics = phone_intrinsics(1024, 1024, 65.0)

    def render():
        tracemalloc.start()
        render_view(scene, c2w, intrinsics, spp=4)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak

    peak = benchmark.pedantic(render, rounds=1, iterations=1)
    benchmark.extra_info["peak_traced_mb"] = round(peak / 2**20, 1)
