"""Binary little-endian PLY of a point cloud with normals and 8-bit colours (x y z nx ny nz red
green blue), the layout 3DGS tools and viewers read. Points without a normal are written with
a zero normal, PLY's usual "none", and read back as NaN."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lhgs.errors import CaptureError
from lhgs.init.base import PointCloud

_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4"),
                    ("red", "u1"), ("green", "u1"), ("blue", "u1")])
_TYPES = {"<f4": "float", "|u1": "uchar"}  # numpy dtype string -> PLY type name
_PROPERTIES = [f"property {_TYPES[_VERTEX[name].str]} {name}" for name in _VERTEX.names]


def write_ply(path: str | Path, cloud: PointCloud) -> None:
    n = len(cloud)
    vertex = np.empty(n, dtype=_VERTEX)
    normals = np.zeros((n, 3)) if cloud.normals is None else np.nan_to_num(cloud.normals, nan=0.0)
    for k, name in enumerate("xyz"):
        vertex[name] = cloud.means[:, k]
        vertex["n" + name] = normals[:, k]
    rgb = np.clip(np.round(np.asarray(cloud.colors) * 255.0), 0, 255).astype(np.uint8)
    for k, name in enumerate(("red", "green", "blue")):
        vertex[name] = rgb[:, k]
    props = "".join(line + "\n" for line in _PROPERTIES)
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(vertex.tobytes())


def read_ply(path: str | Path) -> PointCloud:
    """Read a file written by ``write_ply`` (exactly that vertex layout)."""
    path = Path(path)
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise CaptureError(path, "<header>", data[:20], "not a PLY file")
    header = data[:end].decode("ascii").split("\n")
    expected = ["format binary_little_endian 1.0"] + _PROPERTIES
    lines = [line for line in header if line.startswith(("format", "property"))]
    if lines != expected:
        raise CaptureError(path, "<header>", lines, "expected binary x y z nx ny nz red green blue")
    count = int(next(line.split()[2] for line in header if line.startswith("element vertex")))
    vertex = np.frombuffer(data, dtype=_VERTEX, count=count, offset=end + len(b"end_header\n"))
    normals = np.stack([vertex["nx"], vertex["ny"], vertex["nz"]], 1).astype(np.float32)
    normals[(normals == 0).all(1)] = np.nan
    means = np.stack([vertex["x"], vertex["y"], vertex["z"]], 1).astype(np.float32)
    colors = np.stack([vertex["red"], vertex["green"], vertex["blue"]], 1).astype(np.float32) / 255.0
    return PointCloud(means, colors, normals)
