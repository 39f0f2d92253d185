"""Builds and loads the compiled CPU renderer kernels (``lhgs/render/csrc``) on first use.

The extension is compiled with ``-march=native``, so a build is only valid on CPUs with
the same instruction set: the build name carries a hash of this CPU's model and feature
flags, and a cache shared between different machines keeps one build per CPU kind.
The build directory is ``$TORCH_EXTENSIONS_DIR`` when set, else ``~/.cache/lhgs``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shutil
from pathlib import Path
from types import ModuleType

from lhgs.errors import LhgsError

CSRC = Path(__file__).with_name("csrc")
SOURCES = (
    "raster_common.cpp", "raster_fwd.cpp", "raster_bwd.cpp", "projection_fwd.cpp", "projection_bwd.cpp",
    "isect.cpp", "bindings.cpp",
)
# -O3 for loop vectorisation; -march=native for AVX2/AVX-512 lanes (see the decisions doc);
# no -ffast-math: it would change the threshold comparisons the twin must agree with.
CXX_FLAGS = ("-O3", "-march=native", "-fopenmp")
LD_FLAGS = ("-fopenmp",)


class CompilerNotFoundError(LhgsError):
    """No C++ compiler is available to build the CPU rasterizer."""


def cxx_compiler() -> str:
    """Path of the C++ compiler torch's extension builder will call ($CXX, else ``c++``)."""
    name = os.environ.get("CXX", "c++")
    path = shutil.which(name)
    if path is None:
        raise CompilerNotFoundError(
            f"the CPU rasterizer is a C++ extension compiled on first use, but no C++ compiler "
            f"was found (CXX = {name!r} is not on PATH); install one (for example g++) or set CXX"
        )
    return path


def cpu_tag() -> str:
    """Short hash of this CPU's model and feature flags: the ISA a native build targets."""
    info = platform.machine() + platform.processor()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        lines = cpuinfo.read_text().splitlines()
        info += "".join(line for line in lines if line.startswith(("model name", "flags")))[:4096]
    return hashlib.sha256(info.encode()).hexdigest()[:10]


def build_dir() -> Path:
    root = os.environ.get("TORCH_EXTENSIONS_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "lhgs" / "torch_extensions"
    path.mkdir(parents=True, exist_ok=True)
    return path


@functools.cache
def load() -> ModuleType:
    """The compiled module (``rasterize_fwd/bwd``, ``project_fwd/bwd``, ``isect_tiles_cpu``); compiles it when needed."""
    cxx_compiler()
    from torch.utils.cpp_extension import load as load_extension

    name = f"lhgs_raster_cpu_{cpu_tag()}"
    directory = build_dir() / name
    directory.mkdir(exist_ok=True)
    return load_extension(
        name=name,
        sources=[str(CSRC / s) for s in SOURCES],
        extra_cflags=list(CXX_FLAGS),
        extra_ldflags=list(LD_FLAGS),
        build_directory=str(directory),
        verbose=False,
    )
