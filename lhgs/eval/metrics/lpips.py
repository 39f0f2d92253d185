"""LPIPS (Zhang et al. 2018, v0.1) with the AlexNet trunk, from weight files on disk.

The trunk is AlexNet's ``features`` stack in torchvision's layer layout, so a torchvision
state dict (keys ``features.0.weight`` ...) loads as is; the five linear heads are the
lpips package's v0.1 ``alex.pth`` (keys ``lin0.model.1.weight`` ... ``lin4.model.1.weight``,
1x1 convolutions without bias from 64, 192, 384, 256, 256 channels to 1). Nothing is
downloaded and torchvision is not needed. Where the paths are not configured, ``load_lpips``
looks where the standard tools keep the files (``find_weights``): torchvision's hub cache for
the AlexNet checkpoint, under its published name, its content checked against the hash in that
name, and the lpips package's bundled v0.1 heads, if that package is installed. It returns
``Unavailable`` with the reason when the files are not found, so scoring goes on without LPIPS
and never shows a number it did not compute; the model records the files it read (``files``).

Distance, as the lpips package computes it: inputs in [0, 1] are mapped to [-1, 1] and
standardised by the scaling layer; the activations after each of the five ReLUs are
unit-normalised over channels; the squared difference goes through that layer's head,
is averaged over pixels, and the five layers are summed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from dataclasses import dataclass
from pathlib import Path

import torch

from lhgs.errors import LhgsError

# The lpips package's scaling layer: ImageNet statistics expressed on [-1, 1] inputs.
SHIFT = (-0.030, -0.088, -0.188)
SCALE = (0.458, 0.448, 0.450)
# Added to the channel norm before dividing, as lpips does, so all-zero features stay 0.
NORM_EPS = 1e-10

# torchvision AlexNet ``features``: index -> (in, out, kernel, stride, padding) of each
# convolution; a ReLU follows each, and max-pools (3, stride 2) sit at indices 2 and 5.
CONVS = {
    0: (3, 64, 11, 4, 2),
    3: (64, 192, 5, 1, 2),
    6: (192, 384, 3, 1, 1),
    8: (384, 256, 3, 1, 1),
    10: (256, 256, 3, 1, 1),
}
HEAD_KEYS = tuple(f"lin{i}.model.1.weight" for i in range(len(CONVS)))
# torchvision's AlexNet checkpoint as its hub cache names it; the 8 hex digits are the start of
# the file's SHA-256 (torchvision's own check_hash rule).
TRUNK_FILE = "alexnet-owt-7be5be79.pth"
# The lpips package's bundled heads, relative to its package folder.
HEADS_IN_PACKAGE = Path("weights") / "v0.1" / "alex.pth"


class WeightsError(LhgsError):
    """A weight file lacks a key the network needs, or holds a tensor of the wrong shape."""

    def __init__(self, file: str | Path, key: str, problem: str):
        self.file, self.key, self.problem = str(file), key, problem
        super().__init__(f"{self.file}: {key}: {problem}")


@dataclass(frozen=True)
class LPIPSConfig:
    """Where the LPIPS weights are; both None (the default) means LPIPS is not configured."""

    # torchvision AlexNet state dict; only its ``features.*`` tensors are used.
    trunk_weights: str | None = None
    # lpips v0.1 ``alex.pth``: the five linear heads.
    head_weights: str | None = None

    def validate(self) -> None:
        if (self.trunk_weights is None) != (self.head_weights is None):
            raise ValueError("set both trunk_weights and head_weights, or neither")


@dataclass(frozen=True)
class Unavailable:
    """LPIPS cannot be computed; ``reason`` says why (unconfigured, a missing file)."""

    reason: str


class AlexTrunk(torch.nn.Module):
    """AlexNet's convolutional layers in torchvision's ``features`` layout."""

    def __init__(self):
        super().__init__()
        layers: list[torch.nn.Module] = []
        for index in range(max(CONVS) + 2):
            if index in CONVS:
                c_in, c_out, k, stride, pad = CONVS[index]
                layers.append(torch.nn.Conv2d(c_in, c_out, k, stride=stride, padding=pad))
            elif index - 1 in CONVS:
                layers.append(torch.nn.ReLU())
            else:
                layers.append(torch.nn.MaxPool2d(3, stride=2))
        self.features = torch.nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """[B, 3, H, W] standardised input -> the five post-ReLU activations."""
        outs = []
        for index, layer in enumerate(self.features):
            x = layer(x)
            if index - 1 in CONVS:
                outs.append(x)
        return outs


class LPIPS(torch.nn.Module):
    """LPIPS distance; parameters are frozen (it is a metric)."""

    def __init__(self):
        super().__init__()
        self.files: dict[str, str] = {}  # the weight files read, by setting name
        self.trunk = AlexTrunk()
        self.heads = torch.nn.ModuleList(
            torch.nn.Conv2d(c_out, 1, 1, bias=False) for (_, c_out, _, _, _) in CONVS.values()
        )
        self.register_buffer("shift", torch.tensor(SHIFT).view(1, 3, 1, 1))
        self.register_buffer("scale", torch.tensor(SCALE).view(1, 3, 1, 1))
        self.requires_grad_(False)
        self.eval()

    @classmethod
    def from_files(cls, trunk_path: str | Path, heads_path: str | Path) -> LPIPS:
        """Network with weights from a torchvision AlexNet and an lpips ``alex.pth`` file;
        raises WeightsError naming the file and the key when one is missing or misshapen."""
        model = cls()
        trunk = _read(trunk_path)
        for name, param in model.trunk.features.named_parameters():
            param.copy_(_tensor(trunk, trunk_path, f"features.{name}", param.shape))
        heads = _read(heads_path)
        for key, head in zip(HEAD_KEYS, model.heads):
            head.weight.copy_(_tensor(heads, heads_path, key, head.weight.shape))
        model.files = {"trunk_weights": str(trunk_path), "head_weights": str(heads_path)}
        return model

    def forward(self, pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
        """Images [B, 3, H, W] in [0, 1] (sRGB) -> distances [B] (0 for identical images)."""
        if pred.shape != gt.shape or pred.ndim != 4 or pred.shape[1] != 3:
            raise ValueError(f"LPIPS needs two [B, 3, H, W] images, got {tuple(pred.shape)} and {tuple(gt.shape)}")
        feats_pred = self.trunk(self._standardise(pred))
        feats_gt = self.trunk(self._standardise(gt))
        total = pred.new_zeros(pred.shape[0])
        for head, fp, fg in zip(self.heads, feats_pred, feats_gt):
            diff = (_unit(fp) - _unit(fg)) ** 2  # [B, C_l, H_l, W_l]
            total = total + head(diff).mean(dim=(1, 2, 3))
        return total

    def _standardise(self, image: torch.Tensor) -> torch.Tensor:
        return (2.0 * image - 1.0 - self.shift) / self.scale


def load_lpips(config: LPIPSConfig) -> LPIPS | Unavailable:
    """LPIPS from ``config``'s files (or, unconfigured, the standard tools' files), or Unavailable
    saying which setting or file is missing."""
    paths = {"trunk_weights": config.trunk_weights, "head_weights": config.head_weights}
    if all(p is None for p in paths.values()):
        found = find_weights()
        if isinstance(found, Unavailable):
            return found
        paths = dict(zip(paths, found))
    for field, path in paths.items():
        if path is None:
            return Unavailable(f"LPIPS {field} is unset")
    for field, path in paths.items():
        if not Path(path).is_file():
            return Unavailable(f"LPIPS {field} file not found: {path}")
    return LPIPS.from_files(paths["trunk_weights"], paths["head_weights"])


def find_weights() -> tuple[Path, Path] | Unavailable:
    """(trunk, heads) where torchvision and the lpips package keep them, or why not."""
    hub = _torch_home() / "hub" / "checkpoints" / TRUNK_FILE
    if not hub.is_file():
        return Unavailable(f"LPIPS is not configured (trunk_weights and head_weights are unset) and "
                           f"torchvision's AlexNet is not in its cache ({hub})")
    expected = TRUNK_FILE.rsplit("-", 1)[1].split(".")[0]
    if not hashlib.sha256(hub.read_bytes()).hexdigest().startswith(expected):
        return Unavailable(f"LPIPS: {hub} does not match the hash in its name ({expected}): not used")
    spec = importlib.util.find_spec("lpips")  # finds the package without importing it (nor torchvision)
    if spec is None or not spec.submodule_search_locations:
        return Unavailable(f"LPIPS: the AlexNet trunk is at {hub}, but the lpips package (its v0.1 heads) "
                           "is not installed; set eval.lpips.head_weights")
    heads = Path(next(iter(spec.submodule_search_locations))) / HEADS_IN_PACKAGE
    if not heads.is_file():
        return Unavailable(f"LPIPS: the lpips package has no {HEADS_IN_PACKAGE} ({heads})")
    return hub, heads


def _torch_home() -> Path:
    """torch's cache folder, as torch.hub resolves it: $TORCH_HOME, else $XDG_CACHE_HOME/torch."""
    if "TORCH_HOME" in os.environ:
        return Path(os.environ["TORCH_HOME"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "torch"


def _unit(features: torch.Tensor) -> torch.Tensor:
    """Features [B, C, H, W] divided by their norm over channels."""
    return features / (features.norm(dim=1, keepdim=True) + NORM_EPS)


def _read(path: str | Path) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a truncated or foreign file: say which one
        raise WeightsError(path, "<file>", f"cannot be read as a state dict ({err})") from err
    if not isinstance(state, dict):
        raise WeightsError(path, "<root>", f"expected a state dict, got {type(state).__name__}")
    return state


def _tensor(state: dict, path: str | Path, key: str, shape: torch.Size) -> torch.Tensor:
    if key not in state:
        raise WeightsError(path, key, f"missing key (the file has {len(state)} keys, e.g. {sorted(state)[:3]})")
    value = state[key]
    if not isinstance(value, torch.Tensor) or value.shape != shape:
        got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
        raise WeightsError(path, key, f"expected shape {tuple(shape)}, got {got}")
    return value
