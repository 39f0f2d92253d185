"""The numerics mode of a process: which instruction set and thread counts its floating point
follows, so that a number in a table is the same number on another machine.

``reproducible`` (the default): every layer that picks code by the host CPU is held to one
fixed level, x86-64-v3 (AVX2 + FMA) on x86 and the architecture's baseline elsewhere:

- the compiled rasterizer is built for that level, never ``-march=native`` (lhgs.render.cpu.extension);
- torch's kernel dispatch (``ATEN_CPU_CAPABILITY``), oneDNN's and MKL's instruction sets
  (MKL also in its conditional-reproducibility mode), numba's target CPU, NumPy's and
  OpenCV's run-time dispatch, and OpenBLAS's kernel choice where the host has not set one;
- MKL's vendor check, which comes before all its other choices: every x86 CPU runs MKL's Intel
  code (``lhgs.numerics_mkl``, a library the CLI and the test session start with);
- torch's own ops run at a fixed thread count (``TORCH_THREADS``): their reductions split
  work by thread count. The compiled kernels and the numba kernels give the same bits at any
  thread count, so they use every usable core (or ``LHGS_THREADS``).

``native`` drops all of that for speed: ``-march=native`` and host dispatch at every layer.
Its numbers hold on one machine only, and a sweep never puts both modes into one table.

The pins are environment variables that the libraries read once, on first use, so the mode is
chosen before torch is imported: at ``import lhgs`` from ``LHGS_NUMERICS`` (the CLI and the test
session set it first), and a spawned worker inherits it. What stays machine-dependent: other
architectures (each its own baseline), the compiler version (part of the kernel's build key),
an ``OPENBLAS_CORETYPE`` the host sets itself, and the GPU (gsplat's CUDA kernels).
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from lhgs.errors import LhgsError

MODES = ("reproducible", "native")
ENV_MODE = "LHGS_NUMERICS"
ENV_THREADS = "LHGS_THREADS"
# The variables this module set, so that a native child of a reproducible process drops them.
_ENV_PINNED = "LHGS_NUMERICS_PINNED"
# torch's intra-op threads in the reproducible mode, on any host: two, a CI machine's count. One
# thread cost the cpu step 15-30 % (docs/decisions.md); a many-core host gets its speed from
# `lhgs sweep --jobs N`, and a one-core host runs the two threads interleaved.
TORCH_THREADS = 2
# x86 flags above x86-64-v3 that the pinned layers would otherwise use.
_WIDER_X86 = ("avx512f", "avx512_vnni", "avx_vnni", "amx_tile")


class NumericsError(LhgsError):
    """The process cannot compute in the mode a run asks for."""


def isa_level() -> str:
    """The fixed instruction-set level of the reproducible mode on this architecture."""
    machine = platform.machine().lower()
    if machine in ("x86_64", "amd64"):
        return "x86-64-v3"
    if machine in ("aarch64", "arm64"):
        return "armv8-a"
    return "generic"


def active() -> str:
    """This process's mode (``LHGS_NUMERICS``, default reproducible)."""
    mode = os.environ.get(ENV_MODE, "reproducible")
    if mode not in MODES:
        raise NumericsError(f"{ENV_MODE} = {mode!r}: expected one of {', '.join(MODES)}")
    return mode


def select(mode: str) -> None:
    """Make ``mode`` this process's mode: set (reproducible) or drop (native) the pins.

    Takes effect for libraries not yet used; ``check`` tells whether torch followed.
    """
    if mode not in MODES:
        raise NumericsError(f"numerics = {mode!r}: expected one of {', '.join(MODES)}")
    _drop_pins()
    os.environ[ENV_MODE] = mode
    if mode == "native":
        return
    pins = _pins(isa_level(), cpu_flags())
    pinned = [name for name, value in pins.items() if _pin(name, value)]
    os.environ[_ENV_PINNED] = ",".join(pinned)
    if "numba" in sys.modules:  # its config read the environment at import
        from numba.core import config

        config.reload_config()


def mode_of_argv(argv: list[str]) -> str | None:
    """The mode a command line asks for with ``--set numerics=MODE``, or None."""
    for flag, value in zip(argv, argv[1:]):
        found = re.fullmatch(r"""numerics\s*=\s*["']?(\w+)["']?""", value.strip()) if flag == "--set" else None
        if found:
            return found.group(1)
    return None


@contextmanager
def for_children(mode: str) -> Iterator[None]:
    """Within the block, processes started from this one compute in ``mode`` (their ``import lhgs``
    pins it); this process's own libraries keep the mode they started in."""
    from lhgs import numerics_mkl

    saved = dict(os.environ)
    _drop_pins()
    os.environ[ENV_MODE] = mode
    if mode == "native":  # MKL's own vendor dispatch, as at every other layer
        os.environ["LD_PRELOAD"] = numerics_mkl.preload_without(os.environ.get("LD_PRELOAD", ""))
        if not os.environ["LD_PRELOAD"]:
            del os.environ["LD_PRELOAD"]
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _drop_pins() -> None:
    """Unset the variables an earlier ``select`` set (a user's own settings stay)."""
    for name in filter(None, os.environ.pop(_ENV_PINNED, "").split(",")):
        os.environ.pop(name, None)


def _pin(name: str, value: str) -> bool:
    # OPENBLAS_CORETYPE is set by some hosts because older OpenBLAS builds fail on their CPU:
    # such a setting is kept (and recorded), never overridden.
    if name == "OPENBLAS_CORETYPE" and name in os.environ:
        return False
    os.environ[name] = value
    return True


def _pins(level: str, flags: set[str]) -> dict[str, str]:
    """Environment variables that hold every layer to ``level``."""
    if level != "x86-64-v3":
        return {"NUMBA_CPU_NAME": "generic", "ATEN_CPU_CAPABILITY": "default"}
    pins = {
        "ATEN_CPU_CAPABILITY": "avx2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        # Conditional numerical reproducibility: the same results on every CPU with AVX2.
        "MKL_CBWR": "AVX2,STRICT",
        "NUMBA_CPU_NAME": "haswell",
        "NUMBA_CPU_FEATURES": _HASWELL_FEATURES,
        "NPY_DISABLE_CPU_FEATURES": "X86_V4",
        "OPENBLAS_CORETYPE": "Haswell",
    }
    # OpenCV warns about each named feature the CPU lacks, so only those it has are named.
    opencv = [name for flag, name in (("avx512f", "AVX512-SKX"), ("avx512_vnni", "AVX512-CLX"),
                                      ("avx_vnni", "AVX_VNNI")) if flag in flags]
    if opencv:
        pins["OPENCV_CPU_DISABLE"] = ",".join(opencv)
    return pins


# LLVM's names for the x86-64-v3 feature set (numba compiles for the host's features unless told).
_HASWELL_FEATURES = ",".join("+" + f for f in (
    "64bit", "avx", "avx2", "bmi", "bmi2", "cmov", "crc32", "cx16", "cx8", "f16c", "fma", "fxsr", "lzcnt", "mmx",
    "movbe", "popcnt", "sahf", "sse", "sse2", "sse3", "sse4.1", "sse4.2", "ssse3", "x87", "xsave"))


def tag() -> str:
    """Short name of this process's numerics for cache keys: the level, or native and this CPU's flags."""
    return isa_level() if active() == "reproducible" else f"native-{cpu_flags_sha()}"


def kernel_threads() -> int:
    """Threads of the compiled and numba kernels: ``LHGS_THREADS``, else every usable core."""
    value = os.environ.get(ENV_THREADS)
    if value:
        if not value.isdigit() or int(value) < 1:
            raise NumericsError(f"{ENV_THREADS} = {value!r}: expected a positive integer")
        return int(value)
    return usable_cores()


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask, else the machine's count)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def apply_runtime() -> None:
    """Set this mode's runtime settings (call at a run's start): torch's, the compiled kernels' and
    numba's thread counts, and in the reproducible mode torch's deterministic kernels. Without
    them an accumulating index (the backward of ``x[idx]`` with repeated indices) adds with
    atomics across threads once it exceeds torch's grain size, in whatever order the threads run."""
    import numba
    import torch

    kernels = kernel_threads()
    reproducible = active() == "reproducible"
    torch.set_num_threads(TORCH_THREADS if reproducible else kernels)
    # warn_only: an op with no deterministic CPU kernel warns instead of failing the run.
    torch.use_deterministic_algorithms(reproducible, warn_only=True)
    # The deterministic switch also fills every new tensor with NaN, a debugging aid for code that
    # reads memory it never wrote: about 440 fills a LighthouseGS step, 1.8 ms of its 45. Nothing
    # here reads unwritten memory (the numba kernels' outputs are numpy's empty arrays already).
    torch.utils.deterministic.fill_uninitialized_memory = False
    numba.set_num_threads(min(kernels, numba.config.NUMBA_NUM_THREADS))
    from lhgs.render.cpu import extension as cpu_extension

    if cpu_extension.is_loaded():
        cpu_extension.load().set_kernel_threads(kernels)


def check(mode: str) -> None:
    """Raise unless this process computes in ``mode`` (torch imported before the pins, say)."""
    import torch

    from lhgs import numerics_mkl

    if active() != mode:
        raise NumericsError(f"numerics = {mode!r}, but this process computes in {active()!r}: start it with "
                            f"{ENV_MODE}={mode} (the CLI does so for `--set numerics={mode}`)")
    if mode == "reproducible" and isa_level() == "x86-64-v3" and not {"avx2", "fma"} <= cpu_flags():
        raise NumericsError(f"this CPU ({cpu_model()}) lacks AVX2 or FMA, below the reproducible level x86-64-v3: "
                            f"use numerics = 'native' (its numbers hold on this machine only)")
    if mode == "reproducible":
        if mkl := numerics_mkl.problem():
            raise NumericsError(mkl)
        want = _pins(isa_level(), set()).get("ATEN_CPU_CAPABILITY", "default").upper()
        got = torch.backends.cpu.get_cpu_capability().upper()
        if got != want and not (want == "DEFAULT" and got in ("DEFAULT", "NO AVX")):
            raise NumericsError(f"torch dispatches {got} kernels, not the reproducible {want}: torch was imported "
                                f"before lhgs; import lhgs first (or set {ENV_MODE} before Python starts)")


def cpu_model() -> str:
    return _cpuinfo_field("model name", "Model", "Hardware") or platform.processor() or platform.machine()


def cpu_vendor() -> str | None:
    return _cpuinfo_field("vendor_id")


def cpu_flags() -> set[str]:
    return set((_cpuinfo_field("flags", "Features") or "").split())


def cpu_flags_sha() -> str:
    """Hash of this CPU's model and flags: the instruction set a native build targets."""
    return hashlib.sha256((cpu_model() + " ".join(sorted(cpu_flags()))).encode()).hexdigest()[:10]


def _cpuinfo_field(*keys: str) -> str | None:
    """The value of the first line of /proc/cpuinfo that starts with one of ``keys`` (x86 and Arm
    name their fields differently), or None."""
    for line in _cpuinfo():
        if line.startswith(keys):
            return line.split(":", 1)[1].strip()
    return None


def _cpuinfo() -> list[str]:
    path = Path("/proc/cpuinfo")
    return path.read_text().splitlines() if path.exists() else []


def _kernel_build() -> str | None:
    """The build this process loads (or would load: a run records its environment before its
    first render); None without a compiler."""
    from lhgs.render.cpu import extension as cpu_extension

    try:
        return cpu_extension.build_name()
    except cpu_extension.CompilerNotFoundError:
        return None


def describe() -> dict[str, Any]:
    """What the numbers of this process depend on, for a run's environment.json."""
    import numba
    import torch

    from lhgs import numerics_mkl

    flags, vendor = cpu_flags(), cpu_vendor()
    return {
        "mode": active(),
        "isa": isa_level() if active() == "reproducible" else "native",
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "numba_cpu": numba.config.CPU_NAME or "host",
        "kernel_build": _kernel_build(),
        "torch_threads": torch.get_num_threads(),
        "kernel_threads": kernel_threads(),
        "cpu_model": cpu_model(),
        "cpu_vendor": vendor,
        # "intel": MKL runs its Intel code (on an Intel CPU, or any x86 CPU with lhgs.numerics_mkl's
        # library); "vendor": MKL's own choice for this CPU.
        "mkl_path": "intel" if numerics_mkl.is_active() or vendor == "GenuineIntel" else "vendor",
        "cpu_wider_than_v3": sorted(f for f in _WIDER_X86 if f in flags),
        "cpu_flags_sha": cpu_flags_sha(),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
    }
