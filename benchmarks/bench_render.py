"""Renderer benchmark: the compiled CPU kernel against the PyTorch twin and a typical
vectorised PyTorch rasterizer (peer (b), ``peers/torch_tiles.py``), all in one session.

    LHGS_RENDER_REPORT=render.md pytest benchmarks/bench_render.py --benchmark-only

Stages: "raster_*" time the raster step alone on fixed projected inputs; "full_*" time
``lhgs.render.rasterize`` from 3D parameters (projection, binning, raster, and backward
through all of it; backend "cpu" compiles all three); "projection_fwd_bwd" times the
compiled pinhole projection against its torch twin (resolution barely matters to it, so
only at 160x120). The slow peers are skipped on the large workloads (their padded
[tiles, pixels, K] tensors need GBs and each call takes many seconds); the table shows
those cells as "skipped".
"""

from __future__ import annotations

import functools

import pytest
import torch

from lhgs.render.api import rasterize
from lhgs.render.camera.covariance import covariance_3d, quat_to_rotmat
from lhgs.render.camera.pinhole import project_pinhole, world_to_camera
from lhgs.render.cpu.projection import project_pinhole_cpu
from lhgs.render.cpu.raster import count_reference_evaluations, rasterize_to_pixels_cpu
from lhgs.render.raster_torch import rasterize_to_pixels_torch
from peers import torch_tiles
from render_workloads import Workload, make_scene

WORKLOADS = [
    Workload(dist, n, w, h)
    for dist in ("room", "uniform")
    for n in (10_000, 50_000, 200_000)
    for w, h in ((160, 120), (320, 240), (640, 480))
]
# Peers run while N x pixels stays at most this (320x240 at 10k for peer (b), 320x240 at
# 50k for the twin): beyond it their memory and run time dominate the session.
PEER_WORK_LIMIT = 160 * 120 * 50_000
TWIN_WORK_LIMIT = 320 * 240 * 50_000
TILE_SIZE = 16


def rounds_for(work: Workload) -> int:
    """Fewer rounds for the big workloads keep the whole run within ~10 minutes."""
    size = work.n_gaussians * work.width * work.height
    return 10 if size <= 1e9 else 5 if size <= 5e9 else 3


@functools.cache
def scene(work: Workload):
    return make_scene(work)


@functools.cache
def projected(work: Workload) -> dict:
    """Projected inputs of the raster step (detached), plus random colours [1, N, 3]."""
    s = scene(work)
    with torch.no_grad():
        _, _, meta = rasterize(*s.leaves(), s.viewmats, s.Ks, work.width, work.height, backend="cpu")
    g = torch.Generator().manual_seed(1)
    return {
        "means2d": meta["means2d"], "conics": meta["conics"], "opacities": meta["opacities"],
        "colors": torch.rand(1, work.n_gaussians, 3, generator=g),
        "isect_offsets": meta["isect_offsets"], "flatten_ids": meta["flatten_ids"],
    }


def raster_call(work: Workload, raster_fn, backward: bool):
    p = projected(work)
    leaves = [p[k].detach().clone().requires_grad_(backward) for k in ("means2d", "conics", "colors", "opacities")]

    def run():
        colors, alphas = raster_fn(*leaves, work.width, work.height, TILE_SIZE, p["isect_offsets"],
                                   p["flatten_ids"], None)
        if backward:
            (colors.sum() + alphas.sum()).backward()

    return run


def full_call(work: Workload, impl: str, backward: bool):
    s = scene(work)
    leaves = s.leaves() if backward else [t.detach() for t in s.leaves()]

    def run():
        if impl == "peer":
            image, alpha = torch_tiles.render(*leaves, s.viewmats, s.Ks, work.width, work.height)
        else:
            image, alpha, _ = rasterize(*leaves, s.viewmats, s.Ks, work.width, work.height, backend="cpu")
        if backward:
            (image.sum() + alpha.sum()).backward()

    return run


def measure(benchmark, render_report, work: Workload, stage: str, impl: str, fn) -> None:
    fn()  # warm-up outside the timing: first-use compilation, allocator growth
    benchmark.extra_info.update(workload=work.label, stage=stage, impl=impl)
    benchmark.pedantic(fn, rounds=rounds_for(work) if impl == "cpu" else 3, iterations=1)
    # The best round: the one least disturbed by other processes sharing the two cores.
    render_report.add(work.label, stage, impl, benchmark.stats.stats.min)


def ids(work: Workload) -> str:
    return work.label


@pytest.mark.parametrize("work", WORKLOADS, ids=ids)
@pytest.mark.parametrize("backward", [False, True], ids=["fwd", "fwd_bwd"])
@pytest.mark.parametrize("impl", ["cpu", "twin"])
def test_raster(benchmark, render_report, work, backward, impl):
    if impl == "twin" and work.n_gaussians * work.width * work.height > TWIN_WORK_LIMIT:
        pytest.skip("twin skipped on large workloads (minutes per round)")
    fn = raster_call(work, rasterize_to_pixels_cpu if impl == "cpu" else rasterize_to_pixels_torch, backward)
    measure(benchmark, render_report, work, "raster_fwd_bwd" if backward else "raster_fwd", impl, fn)
    if impl == "cpu" and not backward:
        p = projected(work)
        counts = count_reference_evaluations(p["means2d"], p["conics"], p["colors"], p["opacities"], work.width,
                                             work.height, TILE_SIZE, p["isect_offsets"], p["flatten_ids"])
        render_report.evaluations[work.label] = int(counts.sum())
        benchmark.extra_info["reference_evaluations"] = int(counts.sum())


@pytest.mark.parametrize("work", WORKLOADS, ids=ids)
@pytest.mark.parametrize("backward", [False, True], ids=["fwd", "fwd_bwd"])
@pytest.mark.parametrize("impl", ["cpu", "peer"])
def test_full(benchmark, render_report, work, backward, impl):
    if impl == "peer" and work.n_gaussians * work.width * work.height > PEER_WORK_LIMIT:
        pytest.skip("peer (b) skipped on large workloads (GBs of padded tensors)")
    measure(benchmark, render_report, work, "full_fwd_bwd" if backward else "full_fwd", impl,
            full_call(work, impl, backward))


def projection_call(work: Workload, impl: str):
    """Projection forward and backward of a loss on every output, as the full path needs it."""
    s = scene(work)
    means, quats, scales, opacities = (t.detach().clone().requires_grad_(True)
                                       for t in (s.means, s.quats, s.scales, s.opacities))
    settings = (work.width, work.height, 0.01, 1e10, 0.3, False)  # rasterize's defaults

    def run():
        if impl == "cpu":
            proj = project_pinhole_cpu(means, quats, scales, opacities, s.viewmats, s.Ks, *settings)
        else:
            means_c, covars_c = world_to_camera(means, covariance_3d(quat_to_rotmat(quats), scales), s.viewmats)
            proj = project_pinhole(means_c, covars_c, opacities, s.Ks, *settings)
        (proj.means2d.sum() + proj.conics.sum() + proj.depths.sum() + proj.opacities.sum()).backward()

    return run


@pytest.mark.parametrize("work", [w for w in WORKLOADS if (w.width, w.height) == (160, 120)], ids=ids)
@pytest.mark.parametrize("impl", ["cpu", "twin"])
def test_projection(benchmark, render_report, work, impl):
    measure(benchmark, render_report, work, "projection_fwd_bwd", impl, projection_call(work, impl))


def test_fp32_matmul_peak(benchmark, render_report):
    """This machine's attainable fp32 rate: a 2048^3 matmul on the same threads."""
    n = 2048
    a, b = torch.rand(n, n), torch.rand(n, n)
    benchmark.pedantic(lambda: a @ b, rounds=5, iterations=1, warmup_rounds=1)
    render_report.peak_flops = 2 * n**3 / benchmark.stats.stats.min
