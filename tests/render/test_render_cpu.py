"""The compiled CPU rasterizer against the PyTorch twin and a per-pixel sequential reference."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from lhgs.errors import LhgsError
from lhgs.render.cpu import extension as cpu_extension
from lhgs.render.cpu.raster import count_reference_evaluations, rasterize_to_pixels_cpu
from lhgs.render.raster_torch import rasterize_to_pixels_torch
from tests.fixtures.raster_scenes import RasterScene, bin_scene, random_scene


def render_with_grads(scene: RasterScene, raster_fn, absgrad: bool = False, seed: int = 7):
    """Outputs, input gradients of a random linear loss, and absgrad (or None)."""
    leaves = scene.leaves()
    colors, alphas = scene.call(raster_fn, leaves, absgrad)
    g = torch.Generator().manual_seed(seed)
    loss = ((colors * torch.randn(colors.shape, generator=g)).sum()
            + (alphas * torch.randn(alphas.shape, generator=g)).sum())
    loss.backward()
    # A leaf the graph never reached (no Gaussians) has gradient zero.
    grads = [torch.zeros_like(leaf) if leaf.grad is None else leaf.grad for leaf in leaves]
    return colors.detach(), alphas.detach(), grads, getattr(leaves[0], "absgrad", None)


def assert_relative(actual: torch.Tensor, expected: torch.Tensor, rtol: float = 1e-4, what: str = "") -> None:
    """max |actual - expected| <= rtol * max |expected| (relative to the tensor's scale)."""
    assert torch.isfinite(actual).all(), f"{what}: non-finite values"
    scale = float(expected.abs().max()) if expected.numel() else 0.0
    err = float((actual - expected).abs().max()) if expected.numel() else 0.0
    assert err <= rtol * scale + 1e-12, f"{what}: max error {err:.3g} vs scale {scale:.3g}"


def assert_matches_twin(scene: RasterScene, absgrad: bool = False) -> None:
    ours = render_with_grads(scene, rasterize_to_pixels_cpu, absgrad)
    twin = render_with_grads(scene, rasterize_to_pixels_torch, absgrad)
    for name, a, b in (("colors", ours[0], twin[0]), ("alphas", ours[1], twin[1])):
        assert torch.isfinite(a).all(), name
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5, msg=lambda m: f"{name}: {m}")  # noqa: B023
    for name, a, b in zip(("means2d", "conics", "colors", "opacities", "backgrounds"), ours[2], twin[2]):
        assert_relative(a, b, what=f"d/d{name}")
    if absgrad:
        assert_relative(ours[3], twin[3], what="absgrad")


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(C=1, N=300, D=3, width=64, height=48),
        dict(C=3, N=150, D=7, width=50, height=37),  # colour + depth + normals, cropped edge tiles
        dict(C=2, N=200, D=1, width=33, height=70, with_background=False),
        dict(C=1, N=250, D=4, width=40, height=24, tile_size=8),
        dict(C=2, N=400, D=3, width=48, height=32, opacity=(0.6, 0.99), seed=3),  # early termination
    ],
)
def test_matches_twin_on_random_scenes(kwargs):
    assert_matches_twin(random_scene(**kwargs))


def test_absgrad_matches_twin():
    assert_matches_twin(random_scene(C=2, N=200, D=3, seed=5), absgrad=True)


def composite_pixel(scene: RasterScene, leaves, camera: int, px: float, py: float):
    """One pixel by the sequential front-to-back loop of gsplat's kernel, in float64.

    Returns (colour [D], alpha, number of Gaussians evaluated).
    """
    means2d, conics, colors, opacities = leaves[:4]
    D = colors.shape[-1]
    tile_width = scene.isect_offsets.shape[2]
    slot = ((camera * scene.isect_offsets.shape[1] + int(py) // scene.tile_size) * tile_width
            + int(px) // scene.tile_size)
    offsets = scene.isect_offsets.reshape(-1).tolist() + [scene.flatten_ids.numel()]
    N = means2d.shape[1]
    T = torch.ones((), dtype=torch.float64)
    colour = torch.zeros(D, dtype=torch.float64)
    evaluated = 0
    for i in range(offsets[slot], offsets[slot + 1]):
        evaluated += 1
        c, n = divmod(int(scene.flatten_ids[i]), N)
        dx, dy = means2d[c, n, 0] - (px + 0.5), means2d[c, n, 1] - (py + 0.5)
        a, b, cc = conics[c, n]
        sigma = 0.5 * (a * dx * dx + cc * dy * dy) + b * dx * dy
        alpha = torch.clamp_max(opacities[c, n] * torch.exp(-sigma), 0.999)
        if sigma < 0 or alpha < 1.0 / 255.0:
            continue
        next_T = T * (1 - alpha)
        if next_T <= 1e-4:
            break
        colour = colour + alpha * T * colors[c, n]
        T = next_T
    if scene.backgrounds is not None:
        colour = colour + T * leaves[4][camera]
    return colour, 1 - T, evaluated


def test_absgrad_equals_brute_force_per_pixel_sum():
    """absgrad = sum over pixels of |d L_pixel / d means2d|, each pixel differentiated alone."""
    scene = random_scene(C=1, N=12, D=3, width=20, height=12, sigma_px=(1.0, 4.0), seed=11)
    g = torch.Generator().manual_seed(3)
    w_colour = torch.randn(1, scene.height, scene.width, 3, generator=g)
    w_alpha = torch.randn(1, scene.height, scene.width, 1, generator=g)

    leaves = scene.leaves()
    colors, alphas = scene.call(rasterize_to_pixels_cpu, leaves, absgrad=True)
    ((colors * w_colour).sum() + (alphas * w_alpha).sum()).backward()

    ref_leaves = [t.detach().double().requires_grad_(True) for t in leaves]
    expected = torch.zeros_like(ref_leaves[0])
    for y in range(scene.height):
        for x in range(scene.width):
            colour, alpha, _ = composite_pixel(scene, ref_leaves, 0, x, y)
            loss = (colour * w_colour[0, y, x].double()).sum() + alpha * w_alpha[0, y, x, 0].double()
            if loss.requires_grad:
                expected += torch.autograd.grad(loss, ref_leaves[0], allow_unused=True)[0].abs()
    assert float(expected.abs().max()) > 0
    assert_relative(leaves[0].absgrad.double(), expected, what="absgrad")
    # The plain gradient is the signed sum, so it is bounded by absgrad.
    assert (leaves[0].grad.abs() <= leaves[0].absgrad * (1 + 1e-5) + 1e-7).all()


def test_reference_evaluation_count_matches_sequential_loop():
    scene = random_scene(C=2, N=60, D=3, width=36, height=20, opacity=(0.3, 0.99), seed=2)
    counts = count_reference_evaluations(
        scene.means2d, scene.conics, scene.colors, scene.opacities, scene.width, scene.height,
        scene.tile_size, scene.isect_offsets, scene.flatten_ids,
    )
    leaves = [t.double() for t in scene.leaves()]
    with torch.no_grad():
        expected = [
            sum(composite_pixel(scene, leaves, c, x, y)[2] for y in range(scene.height) for x in range(scene.width))
            for c in range(2)
        ]
    assert counts.tolist() == expected


def test_backward_is_bitwise_deterministic_across_thread_counts():
    scene = random_scene(C=2, N=500, D=3, width=64, height=64, seed=4)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)  # also sets the OpenMP team size the kernel uses
        single = render_with_grads(scene, rasterize_to_pixels_cpu, absgrad=True)
        torch.set_num_threads(2)
        double = render_with_grads(scene, rasterize_to_pixels_cpu, absgrad=True)
    finally:
        torch.set_num_threads(threads)
    for a, b in zip(single[:2] + tuple(single[2]) + (single[3],), double[:2] + tuple(double[2]) + (double[3],)):
        assert torch.equal(a, b)


# --- stiff inputs -----------------------------------------------------------------------


def with_conics(scene: RasterScene, conics: torch.Tensor, radius_px: int) -> RasterScene:
    C, N = scene.opacities.shape
    stiff = replace(scene, conics=conics)
    return bin_scene(stiff, torch.full((C, N, 2), radius_px, dtype=torch.int32), torch.rand(C, N) + 1)


def test_huge_conics_subpixel_gaussians():
    scene = random_scene(C=1, N=300, D=3, width=40, height=30, seed=6)
    conics = torch.tensor([1e6, 0.0, 1e6]).expand(1, 300, 3).clone()
    # Some means sit exactly on pixel centres, where sigma = 0 and alpha = opacity.
    means = scene.means2d.clone()
    means[:, :100] = torch.floor(means[:, :100]) + 0.5
    assert_matches_twin(with_conics(replace(scene, means2d=means), conics, 1))


def test_tiny_conics_screen_filling_gaussians():
    scene = random_scene(C=1, N=80, D=3, width=40, height=30, opacity=(0.01, 0.2), seed=7)
    conics = torch.tensor([1e-6, 2e-7, 3e-6]).expand(1, 80, 3).clone()
    assert_matches_twin(with_conics(scene, conics, 100))


def test_indefinite_and_degenerate_conics():
    """b^2 > ac makes sigma negative in two sectors (skipped there); a = c = b = 0 is flat."""
    scene = random_scene(C=1, N=90, D=3, width=40, height=30, seed=8)
    conics = scene.conics.clone()
    conics[:, :30, 1] = 2.0 * torch.sqrt(conics[:, :30, 0] * conics[:, :30, 2])
    conics[:, 30:40] = 0.0
    conics[:, 40:50, 0] = -0.2
    assert_matches_twin(with_conics(scene, conics, 12), absgrad=True)


@pytest.mark.parametrize("opacity", [(0.0, 1.0 / 255.0 + 1e-4), (0.999, 1.0), (0.99999, 1.0)])
def test_extreme_opacities(opacity):
    assert_matches_twin(random_scene(C=2, N=200, D=3, width=40, height=30, opacity=opacity, seed=9), absgrad=True)


def test_no_gaussians_renders_background():
    scene = random_scene(C=2, N=0, D=3, width=30, height=20)
    assert scene.flatten_ids.numel() == 0
    colors, alphas, grads, _ = render_with_grads(scene, rasterize_to_pixels_cpu)
    expected = scene.backgrounds[:, None, None, :].expand_as(colors)
    assert torch.equal(colors, expected) and torch.equal(alphas, torch.zeros_like(alphas))
    assert grads[0].shape == (2, 0, 2)
    assert_matches_twin(scene)


def test_thousands_of_gaussians_in_one_tile():
    C, N = 1, 3000
    g = torch.Generator().manual_seed(10)
    scene = random_scene(C=C, N=N, D=3, width=16, height=16, sigma_px=(1.0, 8.0), opacity=(0.002, 0.03), seed=10)
    scene = replace(scene, means2d=torch.rand(C, N, 2, generator=g) * 16)
    scene = bin_scene(scene, torch.full((C, N, 2), 24, dtype=torch.int32), torch.rand(C, N, generator=g) + 1)
    assert scene.flatten_ids.numel() == N
    assert_matches_twin(scene, absgrad=True)


# --- errors -----------------------------------------------------------------------------


def test_missing_compiler_gives_a_clear_error(monkeypatch):
    monkeypatch.setenv("CXX", "no-such-compiler")
    cpu_extension.load.cache_clear()
    scene = random_scene(C=1, N=5, width=16, height=16)
    try:
        with pytest.raises(cpu_extension.CompilerNotFoundError, match="no C\\+\\+ compiler.*no-such-compiler"):
            scene.call(rasterize_to_pixels_cpu, scene.leaves())
    finally:
        cpu_extension.load.cache_clear()
    assert issubclass(cpu_extension.CompilerNotFoundError, LhgsError)  # printed as one line by the CLI


def test_bad_shapes_name_the_argument():
    scene = random_scene(C=1, N=5, width=16, height=16)
    with pytest.raises(ValueError, match="conics must have shape"):
        rasterize_to_pixels_cpu(scene.means2d, scene.conics[..., :2], scene.colors, scene.opacities, 16, 16, 16,
                                scene.isect_offsets, scene.flatten_ids)
    with pytest.raises(ValueError, match="isect_offsets must be int32"):
        rasterize_to_pixels_cpu(scene.means2d, scene.conics, scene.colors, scene.opacities, 40, 16, 16,
                                scene.isect_offsets, scene.flatten_ids)


def test_exp_polynomial_accuracy_through_a_single_gaussian():
    """Alpha of one isotropic Gaussian at each pixel equals opacity * exp(-r^2 / 2 s^2) (closed form)."""
    s = 3.0
    scene = random_scene(C=1, N=1, D=1, width=32, height=32, with_background=False)
    scene = replace(scene, means2d=torch.tensor([[[16.0, 16.0]]]), conics=torch.tensor([[[1 / s**2, 0.0, 1 / s**2]]]),
                    opacities=torch.tensor([[0.9]]), colors=torch.ones(1, 1, 1))
    scene = bin_scene(scene, torch.full((1, 1, 2), 16, dtype=torch.int32), torch.ones(1, 1))
    _, alphas = scene.call(rasterize_to_pixels_cpu, scene.leaves())
    yy, xx = torch.meshgrid(torch.arange(32.0) + 0.5, torch.arange(32.0) + 0.5, indexing="ij")
    r2 = ((xx - 16) ** 2 + (yy - 16) ** 2).double()
    expected = 0.9 * torch.exp(-r2 / (2 * s**2))
    expected = torch.where(expected >= 1 / 255, expected, torch.zeros_like(expected))
    assert 250 < int((expected > 0).sum()) < 32 * 32  # the threshold cut is exercised, not only the core
    torch.testing.assert_close(alphas[0, ..., 0].detach().double(), expected, rtol=1e-6, atol=1e-7)
