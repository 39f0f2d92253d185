"""Builds and loads the compiled CPU renderer kernels (``lhgs/render/cpu/csrc``) on first use.

In the reproducible numerics mode (``lhgs.numerics``) the extension is compiled for one fixed
level, x86-64-v3 (AVX2 + FMA) on x86 and the baseline elsewhere, so every CPU of that level runs
the same instructions; its build name carries the level and the compiler version. In the native
mode it is compiled with ``-march=native`` and its name carries a hash of this CPU's model and
flags, so a cache shared between machines keeps one build per CPU kind.
The build directory is ``$TORCH_EXTENSIONS_DIR`` when set, else ``~/.cache/lhgs``; each checkout
of the sources builds in its own folder there (``build_folder``).

torch's builder marks a build in progress with a ``lock`` file that a killed build leaves behind,
and every later load then waits on it forever. Builds here are serialised by an OS file lock
instead (released when its process dies, however it dies); whoever holds it knows that a
``lock`` file left in the folder is stale and removes it.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import os
import re
import shutil
import subprocess
from pathlib import Path
from types import ModuleType

from lhgs import numerics
from lhgs.errors import LhgsError

CSRC = Path(__file__).with_name("csrc")
SOURCES = (
    "raster_common.cpp", "raster_fwd.cpp", "raster_bwd.cpp", "projection_fwd.cpp", "projection_bwd.cpp",
    "isect.cpp", "bindings.cpp",
)
# -O3 for loop vectorisation; no -ffast-math: it would change the threshold comparisons the
# twin must agree with, and reassociate sums by vector width.
BASE_FLAGS = ("-O3", "-fopenmp")
# The instruction set per reproducible level; GCC's default FMA contraction is then the same on
# every CPU of the level.
LEVEL_FLAGS = {"x86-64-v3": ("-march=x86-64-v3", "-mtune=generic"), "armv8-a": ("-march=armv8-a",), "generic": ()}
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


def compile_flags(mode: str | None = None) -> tuple[str, ...]:
    """The C++ flags of the build ``mode`` (default: this process's numerics mode) loads."""
    mode = mode or numerics.active()
    return BASE_FLAGS + (("-march=native",) if mode == "native" else LEVEL_FLAGS[numerics.isa_level()])


def build_name(mode: str | None = None) -> str:
    """Module name of the build: its level (or the native CPU's tag) and the compiler version."""
    mode = mode or numerics.active()
    target = f"native_{numerics.cpu_flags_sha()}" if mode == "native" else numerics.isa_level()
    return re.sub(r"\W", "_", f"lhgs_raster_cpu_{target}_{_compiler_version()}")


@functools.cache
def _compiler_version() -> str:
    try:
        done = subprocess.run([cxx_compiler(), "-dumpfullversion", "-dumpversion"], capture_output=True, text=True,
                              timeout=30, check=False)
    except (OSError, subprocess.SubprocessError):
        return "cxx"
    return Path(cxx_compiler()).name + (done.stdout.strip() or "unknown")


def build_dir() -> Path:
    root = os.environ.get("TORCH_EXTENSIONS_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "lhgs" / "torch_extensions"
    path.mkdir(parents=True, exist_ok=True)
    return path


def build_folder(mode: str | None = None) -> Path:
    """The folder of this checkout's build: the build's name and a hash of the source folder's path.

    torch's ninja file names the sources by path, so two checkouts sharing one folder (a sweep
    run from a worktree at a fixed commit beside the working copy) rebuilt it at every switch,
    two to three minutes each."""
    checkout = hashlib.sha256(str(CSRC.resolve()).encode()).hexdigest()[:8]
    return build_dir() / f"{build_name(mode)}_{checkout}"


@functools.cache
def load() -> ModuleType:
    """The compiled module of this process's numerics mode (``rasterize_fwd/bwd``, ``project_fwd/bwd``,
    ``isect_tiles_cpu``, ``set_kernel_threads``); compiles it when needed."""
    cxx_compiler()
    from torch.utils.cpp_extension import load as load_extension

    name = build_name()
    directory = build_folder()
    directory.mkdir(exist_ok=True)
    with build_guard(directory):
        module = load_extension(
            name=name,
            sources=[str(CSRC / s) for s in SOURCES],
            extra_cflags=list(compile_flags()),
            extra_ldflags=list(LD_FLAGS),
            build_directory=str(directory),
            verbose=False,
        )
    module.set_kernel_threads(numerics.kernel_threads())
    return module


@contextlib.contextmanager
def build_guard(directory: Path):
    """Holds the build folder's OS lock; inside it, torch's own ``lock`` file can only be stale."""
    with open(directory / "build.flock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            (directory / "lock").unlink(missing_ok=True)
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def is_loaded() -> bool:
    return load.cache_info().currsize > 0
