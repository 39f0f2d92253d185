"""The fused SH colour kernel against the torch reference ``sh.sh_to_rgb`` on the concatenated
table: values and the gradients of sh0, shN and the means, for every degree, one and three
cameras, and tables holding more bands than the degree uses."""

from __future__ import annotations

import pytest
import torch

from lhgs.render.colour.sh import sh_to_rgb
from lhgs.render.colour.sh_fused import sh_colors

N = 300


def tables(n_rest: int, seed: int = 0):
    """Random sh0 [N, 1, 3], shN [N, n_rest, 3] and means [N, 3] (metres) around the origin."""
    g = torch.Generator().manual_seed(seed)
    sh0 = 0.6 * torch.randn(N, 1, 3, generator=g)
    shN = 0.3 * torch.randn(N, n_rest, 3, generator=g)
    means = torch.randn(N, 3, generator=g)
    return sh0, shN, means


def centres(C: int) -> torch.Tensor:
    """[C, 3] camera centres (metres) a few metres from the Gaussians, in different directions."""
    return torch.tensor([[0.3, -0.2, -4.0], [3.5, 1.0, 0.5], [-1.0, 4.0, 2.0]])[:C]


def colours_and_grads(fn, sh0, shN, means, weights):
    leaves = [t.clone().requires_grad_(True) for t in (sh0, shN, means)]
    rgb = fn(*leaves)
    (rgb * weights).sum().backward()
    # A leaf the output does not depend on has no gradient: that is a zero one.
    return rgb.detach(), [torch.zeros_like(t) if t.grad is None else t.grad for t in leaves]


@pytest.mark.parametrize("C", [1, 3])
@pytest.mark.parametrize("degree,n_rest", [(0, 0), (1, 3), (2, 8), (3, 15), (1, 15), (0, 15)])
def test_matches_torch_reference(degree, n_rest, C):
    sh0, shN, means = tables(n_rest, seed=degree * 10 + C)
    cams = centres(C)
    weights = torch.randn(C, N, 3, generator=torch.Generator().manual_seed(1))
    fused, fused_grads = colours_and_grads(lambda a, b, m: sh_colors(a, b, degree, m, cams), sh0, shN, means, weights)
    ref, ref_grads = colours_and_grads(
        lambda a, b, m: sh_to_rgb(degree, torch.cat([a, b], dim=1)[None].expand(C, -1, -1, -1), m, cams),
        sh0, shN, means, weights)
    assert fused.shape == (C, N, 3)
    # Some colours are clamped at 0: the clamp is part of what must agree.
    assert (ref == 0).any() or degree == 0
    torch.testing.assert_close(fused, ref, atol=1e-5, rtol=1e-5)
    for name, got, want in zip(("sh0", "shN", "means"), fused_grads, ref_grads):
        torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5,
                                   msg=lambda m: f"grad of {name}: {m}")  # noqa: B023
    # Bands above the degree get no gradient; at degree 0 the colour ignores the view direction.
    assert torch.all(fused_grads[1][:, (degree + 1) ** 2 - 1:] == 0)
    if degree == 0:
        assert torch.all(fused_grads[2] == 0)


def test_position_gradient_is_not_trivial():
    # Guards the parity test above against a reference that passes by giving zeros too.
    sh0, shN, means = tables(15)
    weights = torch.ones(1, N, 3)
    _, grads = colours_and_grads(lambda a, b, m: sh_colors(a, b, 3, m, centres(1)), sh0, shN, means, weights)
    assert grads[2].abs().max() > 1e-2


@pytest.mark.parametrize("degree,n_rest", [(1, 0), (2, 3), (3, 8), (4, 24), (-1, 3)])
def test_degree_beyond_the_table_raises(degree, n_rest):
    sh0, shN, means = tables(n_rest)
    with pytest.raises(ValueError, match="sh_degree"):
        sh_colors(sh0, shN, degree, means, centres(1))
