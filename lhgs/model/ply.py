"""The Gaussians as a standard 3DGS ``.ply`` (graphdeco's attribute layout), which common
splat viewers open.

One binary little-endian ``vertex`` element, every property ``float``, in this order::

    x y z  nx ny nz  f_dc_0..2  f_rest_0..(3K-1)  opacity  scale_0..2  rot_0..3

Values are the raw parameters as trained: ``opacity`` is the logit, ``scale_*`` are log
standard deviations (metres), ``rot_*`` is the quaternion (w, x, y, z) as stored,
unnormalised. ``f_rest`` is channel-major: column ``c*K + j`` holds ``shN[:, j, c]``, higher-band
coefficient j (0-based) of colour channel c. Normals are written as zero (3DGS has none).

The reader finds properties by name, so files from writers that order them differently or omit
the normals (gsplat's exporter) also load; a missing, repeated, non-float or unknown property is
an error naming the file and the property.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lhgs.errors import CaptureError
from lhgs.model.gaussians import PARAM_NAMES
from lhgs.run.atomic import atomic_writer

_NORMALS = ("nx", "ny", "nz")
_END = b"end_header\n"


def property_names(k: int) -> list[str]:
    """The standard property order for K higher-band SH coefficients per channel."""
    return (
        ["x", "y", "z", *_NORMALS, "f_dc_0", "f_dc_1", "f_dc_2"]
        + [f"f_rest_{i}" for i in range(3 * k)]
        + ["opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    )


def write_gaussian_ply(path: str | Path, params: dict[str, Tensor]) -> None:
    """Write raw ``params`` (``GaussianModel.params``) to ``path`` atomically.

    means [N, 3], quats [N, 4], scales [N, 3] log, opacities [N] logit, sh0 [N, 1, 3],
    shN [N, K, 3]. Values are stored as float32 (the training dtype, so float32 round-trips
    bitwise).
    """
    missing = [name for name in PARAM_NAMES if name not in params]
    if missing:
        raise ValueError(f"{path}: params lack {missing} (expected {list(PARAM_NAMES)})")
    raw = {name: params[name].detach().to("cpu", torch.float32) for name in PARAM_NAMES}
    n, k = _check_shapes(path, raw)
    columns = torch.cat([
        raw["means"],
        torch.zeros(n, 3),
        raw["sh0"].reshape(n, 3),
        raw["shN"].transpose(1, 2).reshape(n, 3 * k),  # [N, 3, K]: channel-major
        raw["opacities"].reshape(n, 1),
        raw["scales"],
        raw["quats"],
    ], dim=1)  # [N, 17 + 3K]
    props = "".join(f"property float {name}\n" for name in property_names(k))
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n"
    with atomic_writer(path) as fh:
        fh.write(header.encode("ascii"))
        fh.write(columns.numpy().astype("<f4", copy=False).tobytes())


def _check_shapes(path: str | Path, raw: dict[str, Tensor]) -> tuple[int, int]:
    n = raw["means"].shape[0]
    k = raw["shN"].shape[1] if raw["shN"].dim() == 3 else -1
    expected = {"means": (n, 3), "quats": (n, 4), "scales": (n, 3), "opacities": (n,), "sh0": (n, 1, 3),
                "shN": (n, k, 3)}
    for name, shape in expected.items():
        if tuple(raw[name].shape) != shape:
            raise ValueError(f"{path}: {name} has shape {tuple(raw[name].shape)}, expected {shape} (N={n}, K={k})")
    return n, k


def read_gaussian_ply(path: str | Path) -> dict[str, Tensor]:
    """Read a 3DGS ``.ply`` into the raw parameter dict ``write_gaussian_ply`` takes."""
    path = Path(path)
    data = path.read_bytes()
    count, names, offset = _parse_header(path, data)
    k = _check_properties(path, names)
    stride = 4 * len(names)
    if len(data) - offset < count * stride:
        raise CaptureError(path, "element vertex", count, f"file ends after {len(data) - offset} bytes of vertex data, "
                           f"{count} vertices of {len(names)} floats need {count * stride} (truncated file?)")
    table = np.frombuffer(data, dtype="<f4", count=count * len(names), offset=offset).reshape(count, len(names))
    col = {name: i for i, name in enumerate(names)}

    def take(*cols: str) -> Tensor:  # [N, len(cols)] float32, a copy owning its memory
        return torch.from_numpy(np.ascontiguousarray(table[:, [col[c] for c in cols]], dtype=np.float32))

    return {
        "means": take("x", "y", "z"),
        "quats": take("rot_0", "rot_1", "rot_2", "rot_3"),
        "scales": take("scale_0", "scale_1", "scale_2"),
        "opacities": take("opacity").reshape(count),
        "sh0": take("f_dc_0", "f_dc_1", "f_dc_2").reshape(count, 1, 3),
        "shN": take(*(f"f_rest_{i}" for i in range(3 * k))).reshape(count, 3, k).transpose(1, 2).contiguous(),
    }


def _parse_header(path: Path, data: bytes) -> tuple[int, list[str], int]:
    """(vertex count, property names in file order, byte offset of the vertex data)."""
    end = data.find(_END)
    if not data.startswith(b"ply\n") or end < 0:
        raise CaptureError(path, "<header>", data[:20], "not a PLY file (no 'ply' magic or no end_header)")
    lines = [line.strip() for line in data[:end].decode("ascii", errors="replace").split("\n")[1:]]
    count, names, elements = None, [], []
    for line in lines:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if words[1:] != ["binary_little_endian", "1.0"]:
                raise CaptureError(path, "format", " ".join(words[1:]), "expected binary_little_endian 1.0")
        elif words[0] == "element":
            elements.append(words[1] if len(words) > 1 else "")
            if elements[-1] == "vertex" and len(words) == 3 and words[2].isdigit():
                count = int(words[2])
        elif words[0] == "property" and elements and elements[-1] == "vertex":
            if len(words) != 3 or words[1] not in ("float", "float32"):
                raise CaptureError(path, words[-1], line, "every vertex property must be a plain float")
            names.append(words[2])
    if elements != ["vertex"] or count is None:
        raise CaptureError(path, "element", elements, "expected exactly one element: 'element vertex <count>'")
    return count, names, end + len(_END)


def _check_properties(path: Path, names: list[str]) -> int:
    """Number K of higher-band SH coefficients per channel; raises on a bad property set."""
    for name in names:
        if names.count(name) > 1:
            raise CaptureError(path, name, names.count(name), "property appears more than once")
    rest = sum(name.startswith("f_rest_") for name in names)
    if rest % 3:
        raise CaptureError(path, "f_rest_*", rest, "the number of f_rest properties must be a multiple of 3")
    expected = property_names(rest // 3)
    # Normals carry nothing in 3DGS; some writers leave all three out.
    optional = set(_NORMALS) if not set(_NORMALS) & set(names) else set()
    for name in expected:
        if name not in names and name not in optional:
            raise CaptureError(path, name, "<absent>", "missing property of the 3DGS layout")
    for name in names:
        if name not in expected:
            raise CaptureError(path, name, "<present>", "unexpected property (not in the 3DGS layout)")
    return rest // 3
