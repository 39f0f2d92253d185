"""MKL's vendor check, answered once for every x86 CPU: the reproducible mode runs MKL's Intel code.

torch's CPU wheels link MKL, which picks its kernels by the CPU's vendor before anything else.
On an Intel CPU it follows ``MKL_CBWR`` (held to AVX2 by ``lhgs.numerics``). On any other vendor
it runs code of its own choosing and ignores that setting. That code reaches far:

- torch's ``exp``, ``log``, ``sqrt``, ``erf`` and ``tan`` on float tensors (MKL's vector maths);
- small matrix products and matrix-vector products;
- LAPACK: ``solve``, ``eigh``, ``svd``, ``inv``, ``cholesky``.

Measured on an AMD EPYC against the same binary under an emulated Intel CPU (docs/decisions.md,
"MKL's vendor check"): 26 of 62 torch ops gave other bits, and the smoke sweep's metrics moved
by up to 0.6 dB against a reference made on an Intel Xeon.

MKL asks one exported function, ``mkl_serv_intel_cpu_true``, whether the CPU is Intel's. A
library loaded ahead of torch (``LD_PRELOAD``) that answers yes makes every x86-64-v3 CPU run
the same AVX2 code: with it that AMD machine reproduced the Intel reference to the last digit.
The answer is the one an Intel CPU's MKL gives itself, so on Intel hosts nothing changes.

The dynamic loader reads ``LD_PRELOAD`` only when a process starts. The command line and the
test session therefore start themselves again, once, with it (``restart_with_intel_path``), and
the processes they start inherit it. Any other process that asks for the reproducible mode
without it fails ``lhgs.numerics.check`` with the command to use.

Not covered: a few of MKL's Intel kernels use the CPU's approximate reciprocal instructions,
whose last bits differ between vendors (measured: ``log10``, ``asin``, ``acos`` and float32
``lstsq``). lhgs uses none of them on tensors; its PSNR is a float64 ``math.log10``.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from lhgs.errors import LhgsError

LIBRARY_NAME = "lhgs_mkl_intel_path.so"
# A symbol of the library alone, so that a process can tell whether the loader mapped it.
MARKER = "lhgs_mkl_intel_path"
SOURCE = f"""
extern "C" int mkl_serv_intel_cpu_true(void) {{ return 1; }}
extern "C" int mkl_serv_intel_cpu(void) {{ return 1; }}
extern "C" int {MARKER}(void) {{ return 1; }}
"""
# Set in the restarted process: a second restart would loop if the loader refused the library.
ENV_RESTARTED = "LHGS_MKL_RESTARTED"


class IntelPathError(LhgsError):
    """The library that sends MKL down its Intel code paths cannot be built."""


def applies(mode: str | None = None) -> bool:
    """Whether ``mode`` (default: this process's) pins MKL's code path: reproducible, on x86 Linux,
    whose loader reads ``LD_PRELOAD`` (elsewhere MKL keeps its own vendor dispatch: docs/decisions.md)."""
    from lhgs import numerics

    return ((mode or numerics.active()) == "reproducible" and numerics.isa_level() == "x86-64-v3"
            and sys.platform.startswith("linux"))


def is_active() -> bool:
    """Whether the loader mapped the library into this process (ahead of torch's MKL)."""
    return hasattr(ctypes.CDLL(None), MARKER)


def library() -> Path:
    """The compiled library (built on first use with the C++ compiler of the CPU kernels)."""
    from lhgs.render.cpu import extension

    path = extension.build_dir() / LIBRARY_NAME
    if path.exists():
        return path
    compiler = extension.cxx_compiler()
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        source, built = Path(tmp) / "intel_path.cpp", Path(tmp) / LIBRARY_NAME
        source.write_text(SOURCE)
        done = subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-o", str(built), str(source)],
                              capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            raise IntelPathError(f"{compiler} could not build {path}: {done.stderr.strip()[-400:]}")
        os.replace(built, path)  # atomic: a concurrent process sees the whole library or none
    return path


def preload_with(value: str, path: Path) -> str:
    """An ``LD_PRELOAD`` value with ``path`` first (a user's own entries kept after it)."""
    return " ".join([str(path), *(e for e in _entries(value) if e != str(path))])


def preload_without(value: str) -> str:
    """An ``LD_PRELOAD`` value without the library (for a native-mode child)."""
    return " ".join(e for e in _entries(value) if Path(e).name != LIBRARY_NAME)


def _entries(value: str) -> list[str]:
    return value.replace(":", " ").split()


def restart_needed() -> bool:
    """Whether this process's mode needs the library, the loader did not map it, and the process
    has not been started again for it already."""
    return applies() and not is_active() and not os.environ.get(ENV_RESTARTED)


def restart_with_intel_path() -> None:
    """Start this process again with the library preloaded, when ``restart_needed``; returns only
    when no restart is needed (or possible: ``lhgs.numerics.check`` then says why)."""
    if is_active():  # the restart took: its marker is not the children's (they inherit the library)
        os.environ.pop(ENV_RESTARTED, None)
    if not restart_needed():
        return
    try:
        path = library()
    except LhgsError:
        return
    env = {**os.environ, "LD_PRELOAD": preload_with(os.environ.get("LD_PRELOAD", ""), path), ENV_RESTARTED: "1"}
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, sys.orig_argv, env)


def restart_pytest(config) -> None:
    """``restart_with_intel_path`` from a pytest session's ``pytest_configure(config)``, after
    handing back the terminal that pytest's output capture holds (the new process writes to it)."""
    if restart_needed():
        capture = config.pluginmanager.getplugin("capturemanager")
        if capture is not None:
            capture.stop_global_capturing()
    restart_with_intel_path()


def problem() -> str | None:
    """Why this process's MKL may not run its Intel code, or None when it does (or need not)."""
    if not applies() or is_active():
        return None
    return ("MKL picks its code by the CPU's vendor, and this process was started without the library that "
            "holds it to one path: run through `lhgs` or `python -m lhgs` (they restart with it), or start "
            f"Python with LD_PRELOAD={_library_or_hint()}")


def _library_or_hint() -> str:
    try:
        return str(library())
    except LhgsError as err:
        return f"<not built: {err}>"
