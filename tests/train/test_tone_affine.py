"""Per-frame affine tone correction: a known gain and bias are recovered by its own optimiser
with the render held fixed; gains stay positive; the first frame is held at identity."""

from __future__ import annotations

import torch

from lhgs.tone.affine import AffineTone, ToneAffine

H, W = 12, 16


def renders(C: int, seed: int = 0) -> torch.Tensor:
    """[C, H, W, 3] fixed renders with every channel spread over [0.1, 0.8] (display units)."""
    return 0.1 + 0.7 * torch.rand(C, H, W, 3, generator=torch.Generator().manual_seed(seed))


def fit(module: ToneAffine, image: torch.Tensor, target: torch.Tensor, ids: torch.Tensor, steps: int,
        cfg: AffineTone = AffineTone()) -> None:
    opt = cfg.optimizer(module, steps)
    for _ in range(steps):
        loss = (module(image, ids) - target).abs().mean()
        loss.backward()
        opt.step()
        opt.zero_grad()


def test_identity_at_start():
    image = renders(3)
    assert torch.equal(ToneAffine(3)(image, torch.arange(3)), image)
    assert torch.equal(ToneAffine(3, hold_first=False)(image, torch.arange(3)), image)


def test_known_gain_and_bias_are_recovered():
    gain = torch.tensor([[1.3, 0.9, 1.1], [0.8, 1.05, 1.2]])  # [C, 3]
    bias = torch.tensor([[0.05, -0.03, 0.0], [-0.02, 0.04, 0.03]])
    image = renders(2)
    target = image * gain[:, None, None] + bias[:, None, None]
    module = AffineTone(hold_first=False).build(2)
    ids = torch.arange(2)
    # The default gain lr (5e-3 on the log gain) needs ~60 steps to reach log 1.3; the rest lets
    # the decayed rates settle.
    fit(module, image, target, ids, 600, AffineTone(hold_first=False))
    torch.testing.assert_close(module.gain_bias(ids)[0].detach(), gain, atol=2e-3, rtol=0)
    torch.testing.assert_close(module.biases.detach(), bias, atol=2e-3, rtol=0)
    rows = module.rows()
    torch.testing.assert_close(torch.exp(rows["log_gains"]), gain, atol=2e-3, rtol=0)


def test_gains_stay_positive():
    module = ToneAffine(2, hold_first=False)
    with torch.no_grad():
        module.log_gains.fill_(-80.0)  # a gain of ~2e-35: still a positive float32
    assert torch.all(module.gain_bias(torch.arange(2))[0] > 0)
    with torch.no_grad():
        module.log_gains.fill_(-1e4)  # underflows to 0, and never below
    assert torch.all(module.gain_bias(torch.arange(2))[0] >= 0)
    # A target that only a negative gain could reach drives the gain towards 0, not past it.
    module = ToneAffine(1, hold_first=False)
    image = renders(1)
    fit(module, image, -image, torch.arange(1), 200, AffineTone(hold_first=False, gain_lr=0.5, bias_lr=1e-6))
    gains = module.gain_bias(torch.arange(1))[0]
    assert torch.all(gains > 0) and torch.all(gains < 0.05)


def test_first_frame_is_held():
    module = ToneAffine(3)
    image = renders(3)
    ids = torch.arange(3)
    target = image * 1.5 + 0.1
    fit(module, image, target, ids, 5)
    rows = module.rows()
    assert torch.equal(rows["log_gains"][0], torch.zeros(3)) and torch.equal(rows["biases"][0], torch.zeros(3))
    assert torch.equal(module(image[:1], ids[:1]), image[:1])
    assert torch.all(rows["log_gains"][1:] > 0)  # the free frames did move towards the target
    assert torch.all(rows["biases"][1:] > 0)
