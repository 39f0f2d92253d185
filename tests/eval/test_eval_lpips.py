"""LPIPS loads torchvision-layout trunk and lpips-layout head files and computes the
distance exactly as an independent functional re-statement of Zhang et al.'s v0.1;
unconfigured, it finds them where torchvision's cache and the lpips package keep them (fake
ones here: a cache folder and a package folder); unconfigured and unfound or missing weights
give Unavailable, wrong files a WeightsError."""

from __future__ import annotations

import hashlib
import importlib.util

import pytest
import torch
import torch.nn.functional as F

from lhgs.eval.metrics import lpips as lpips_module
from lhgs.eval.metrics.lpips import LPIPS, LPIPSConfig, Unavailable, WeightsError, load_lpips

# torchvision AlexNet features: (key index, out, in, kernel) of its five convolutions.
CONV_SHAPES = [(0, 64, 3, 11), (3, 192, 64, 5), (6, 384, 192, 3), (8, 256, 384, 3), (10, 256, 256, 3)]


def _random_weights(seed: int) -> tuple[dict, dict]:
    g = torch.Generator().manual_seed(seed)
    trunk, heads = {}, {}
    for i, (idx, c_out, c_in, k) in enumerate(CONV_SHAPES):
        trunk[f"features.{idx}.weight"] = torch.randn(c_out, c_in, k, k, generator=g) / (c_in * k * k) ** 0.5
        trunk[f"features.{idx}.bias"] = 0.1 * torch.randn(c_out, generator=g)
        heads[f"lin{i}.model.1.weight"] = torch.rand(1, c_out, 1, 1, generator=g)  # heads are >= 0, as trained
    # A torchvision file also holds the classifier; LPIPS must ignore it.
    trunk["classifier.1.weight"] = torch.zeros(4, 4)
    return trunk, heads


def _save(tmp_path, trunk: dict, heads: dict) -> tuple[str, str]:
    trunk_path, heads_path = tmp_path / "alexnet.pth", tmp_path / "alex.pth"
    torch.save(trunk, trunk_path)
    torch.save(heads, heads_path)
    return str(trunk_path), str(heads_path)


def _reference(trunk: dict, heads: dict, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """LPIPS written out with functional ops, from the paper and the lpips package's layout."""
    shift = torch.tensor([-0.030, -0.088, -0.188]).view(1, 3, 1, 1)
    scale = torch.tensor([0.458, 0.448, 0.450]).view(1, 3, 1, 1)

    def features(img):
        h = (img * 2 - 1 - shift) / scale
        outs = []
        h = F.relu(F.conv2d(h, trunk["features.0.weight"], trunk["features.0.bias"], stride=4, padding=2))
        outs.append(h)
        h = F.max_pool2d(h, 3, 2)
        h = F.relu(F.conv2d(h, trunk["features.3.weight"], trunk["features.3.bias"], padding=2))
        outs.append(h)
        h = F.max_pool2d(h, 3, 2)
        for idx in (6, 8, 10):
            h = F.relu(F.conv2d(h, trunk[f"features.{idx}.weight"], trunk[f"features.{idx}.bias"], padding=1))
            outs.append(h)
        return outs

    total = 0
    for i, (a, b) in enumerate(zip(features(x), features(y))):
        a = a / (torch.sqrt((a**2).sum(1, keepdim=True)) + 1e-10)
        b = b / (torch.sqrt((b**2).sum(1, keepdim=True)) + 1e-10)
        total = total + F.conv2d((a - b) ** 2, heads[f"lin{i}.model.1.weight"]).mean(dim=(1, 2, 3))
    return total


def test_distance_equals_functional_reference(tmp_path):
    trunk, heads = _random_weights(0)
    model = LPIPS.from_files(*_save(tmp_path, trunk, heads))
    g = torch.Generator().manual_seed(1)
    gt = torch.rand(2, 3, 48, 64, generator=g)
    pred = (gt + 0.1 * torch.randn(gt.shape, generator=g)).clamp(0, 1)
    got = model(pred, gt)
    assert got.shape == (2,)
    torch.testing.assert_close(got, _reference(trunk, heads, pred, gt), rtol=1e-5, atol=1e-7)
    assert torch.all(got > 0)
    # Further from the truth, larger distance; identical images, zero.
    assert torch.all(model(torch.rand(2, 3, 48, 64, generator=g), gt) > got)
    assert torch.all(model(gt, gt) == 0)
    assert not any(p.requires_grad for p in model.parameters())


def test_load_lpips_reads_configured_files(tmp_path):
    trunk, heads = _random_weights(2)
    trunk_path, heads_path = _save(tmp_path, trunk, heads)
    model = load_lpips(LPIPSConfig(trunk_weights=trunk_path, head_weights=heads_path))
    assert isinstance(model, LPIPS)
    x = torch.rand(1, 3, 64, 64)
    torch.testing.assert_close(model(x, 1 - x), _reference(trunk, heads, x, 1 - x), rtol=1e-5, atol=1e-7)


def test_unconfigured_or_missing_is_unavailable(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty_cache"))  # no torchvision checkpoint to find
    result = load_lpips(LPIPSConfig())
    assert isinstance(result, Unavailable) and "not configured" in result.reason
    missing = str(tmp_path / "nowhere.pth")
    result = load_lpips(LPIPSConfig(trunk_weights=missing, head_weights=missing))
    assert isinstance(result, Unavailable) and missing in result.reason
    result = load_lpips(LPIPSConfig(trunk_weights=missing))
    assert isinstance(result, Unavailable) and "head_weights" in result.reason
    with pytest.raises(ValueError, match="both"):
        LPIPSConfig(trunk_weights=missing).validate()


def test_wrong_keys_or_shapes_name_the_file_and_key(tmp_path):
    trunk, heads = _random_weights(3)
    del trunk["features.3.weight"]
    trunk_path, heads_path = _save(tmp_path, trunk, heads)
    with pytest.raises(WeightsError, match=r"alexnet\.pth: features\.3\.weight: missing key"):
        LPIPS.from_files(trunk_path, heads_path)
    trunk, heads = _random_weights(3)
    heads["lin4.model.1.weight"] = torch.zeros(1, 128, 1, 1)
    trunk_path, heads_path = _save(tmp_path, trunk, heads)
    with pytest.raises(WeightsError, match=r"alex\.pth: lin4\.model\.1\.weight: expected shape \(1, 256, 1, 1\)"):
        LPIPS.from_files(trunk_path, heads_path)
    (tmp_path / "junk.pth").write_text("not a state dict")
    with pytest.raises(WeightsError, match=r"junk\.pth: <file>: cannot be read"):
        LPIPS.from_files(str(tmp_path / "junk.pth"), heads_path)


def _standard_places(tmp_path, monkeypatch, trunk: dict, heads: dict, named_by_hash: bool = True):
    """A torch cache with the trunk under torchvision's naming rule, and an lpips package folder
    holding the heads, on the import path."""
    checkpoints = tmp_path / "torch_home" / "hub" / "checkpoints"
    checkpoints.mkdir(parents=True)
    staged = tmp_path / "trunk.pth"
    torch.save(trunk, staged)
    digest = hashlib.sha256(staged.read_bytes()).hexdigest()[:8] if named_by_hash else "00000000"
    monkeypatch.setattr(lpips_module, "TRUNK_FILE", f"alexnet-owt-{digest}.pth")
    staged.rename(checkpoints / lpips_module.TRUNK_FILE)
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    package = tmp_path / "site" / "lpips"
    (package / "weights" / "v0.1").mkdir(parents=True)
    (package / "__init__.py").write_text("raise ImportError('finding the heads must not import the package')\n")
    torch.save(heads, package / "weights" / "v0.1" / "alex.pth")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    return checkpoints / lpips_module.TRUNK_FILE, package / "weights" / "v0.1" / "alex.pth"


def test_unconfigured_lpips_finds_the_standard_files_and_names_them(tmp_path, monkeypatch):
    trunk, heads = _random_weights(3)
    trunk_path, heads_path = _standard_places(tmp_path, monkeypatch, trunk, heads)
    model = load_lpips(LPIPSConfig())
    assert isinstance(model, LPIPS)
    assert model.files == {"trunk_weights": str(trunk_path), "head_weights": str(heads_path)}
    x = torch.rand(1, 3, 64, 64)
    torch.testing.assert_close(model(x, 1 - x), _reference(trunk, heads, x, 1 - x), rtol=1e-5, atol=1e-7)


def test_a_cached_trunk_that_fails_its_hash_or_lacks_heads_is_not_used(tmp_path, monkeypatch):
    trunk, heads = _random_weights(4)
    trunk_path, _ = _standard_places(tmp_path, monkeypatch, trunk, heads, named_by_hash=False)
    result = load_lpips(LPIPSConfig())
    assert isinstance(result, Unavailable) and "hash" in result.reason and str(trunk_path) in result.reason
    # Named by its hash, but no lpips package anywhere: the heads are missing, and it says so.
    hashed = trunk_path.with_name(f"alexnet-owt-{hashlib.sha256(trunk_path.read_bytes()).hexdigest()[:8]}.pth")
    trunk_path.rename(hashed)
    monkeypatch.setattr(lpips_module, "TRUNK_FILE", hashed.name)
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    result = load_lpips(LPIPSConfig())
    assert isinstance(result, Unavailable) and "lpips package" in result.reason


def _fake_torchvision(trunk: dict):
    """A stand-in for torchvision, whose build cannot load beside this torch: ``models.alexnet``
    gives torchvision's ``features`` layout holding ``trunk``'s weights, all the lpips package
    reads of it."""
    import types

    from lhgs.eval.metrics.lpips import AlexTrunk

    def alexnet(pretrained=False, **_):
        net = AlexTrunk()
        net.features.load_state_dict({k.removeprefix("features."): v for k, v in trunk.items()
                                      if k.startswith("features.")})
        return net

    package, models = types.ModuleType("torchvision"), types.ModuleType("torchvision.models")
    models.alexnet = alexnet
    package.models = models
    return package, models


@pytest.mark.skipif(importlib.util.find_spec("lpips") is None, reason="the lpips package is not installed")
def test_parity_with_the_lpips_package_on_random_trunk_weights(tmp_path, monkeypatch):
    import sys

    trunk, _ = _random_weights(3)
    package, models = _fake_torchvision(trunk)
    monkeypatch.setitem(sys.modules, "torchvision", package)
    monkeypatch.setitem(sys.modules, "torchvision.models", models)
    for name in [m for m in sys.modules if m == "lpips" or m.startswith("lpips.")]:
        monkeypatch.delitem(sys.modules, name)
    import lpips

    # The package's own v0.1 heads, the random trunk in both.
    reference = lpips.LPIPS(net="alex", version="0.1", pretrained=True, pnet_rand=True, verbose=False).eval()
    heads = importlib.util.find_spec("lpips").submodule_search_locations[0] + "/weights/v0.1/alex.pth"
    trunk_path = tmp_path / "alexnet.pth"
    torch.save(trunk, trunk_path)
    ours = LPIPS.from_files(trunk_path, heads)
    g = torch.Generator().manual_seed(5)
    x, y = torch.rand(3, 3, 64, 80, generator=g), torch.rand(3, 3, 64, 80, generator=g)
    with torch.no_grad():
        theirs = reference(x, y, normalize=True).flatten()  # inputs in [0, 1], as ours
    torch.testing.assert_close(ours(x, y), theirs, rtol=1e-5, atol=1e-5)
    assert theirs.min() > 0
