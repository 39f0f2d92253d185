"""MKL held to its Intel code on every x86 CPU (lhgs.numerics_mkl): the session runs with the
library, the ops whose code MKL picks by vendor give the bits of MKL's Intel kernels, and a
process started without it is refused in the reproducible mode and restarted by the CLI."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lhgs import numerics, numerics_mkl

ROOT = Path(__file__).resolve().parents[2]
needs_x86 = pytest.mark.skipif(numerics.isa_level() != "x86-64-v3", reason="MKL's vendor check is x86's")


def _inputs() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    # NumPy's generator, not torch's: its bits are the same everywhere and use no MKL.
    rng = np.random.default_rng(7)
    a = torch.from_numpy(rng.standard_normal((64, 33)).astype(np.float32))
    small = torch.from_numpy(rng.standard_normal((2, 4, 4)).astype(np.float32))
    m = torch.from_numpy(rng.standard_normal((6, 6)))
    return a, small, m, m @ m.T + torch.eye(6, dtype=torch.float64)


def _vendor_sensitive_ops() -> dict[str, torch.Tensor]:
    """Ops whose bits differed between MKL's Intel and AMD code (measured under emulated CPUs)."""
    a, small, m, spd = _inputs()
    return {"exp": a.exp(), "log": (a.abs() + 1e-3).log(), "sqrt": (a.abs() + 1e-3).sqrt(), "erf": a.erf(),
            "tan": (a * 0.5).tan(), "logsumexp": a.logsumexp(1), "mm_4x4": small[0] @ small[1],
            "mv": a @ a[0, :33], "solve": torch.linalg.solve(spd, m), "eigh": torch.linalg.eigh(spd)[0],
            "inv": torch.linalg.inv(spd), "cholesky": torch.linalg.cholesky(spd)}


# SHA-256 (first 16 hex) of each op's output under MKL's Intel kernels in torch 2.13.0: made on an
# AMD EPYC with the library, and equal to the same ops under an emulated Intel Haswell without it.
INTEL_MKL = {
    "exp": "9cc3292cb34b5512", "log": "3c562535fb2b79e4", "sqrt": "0515cce5193bde6c", "erf": "85ae0061d1884ce7",
    "tan": "43c0c2440b131914", "logsumexp": "bc27d7b8ac7ef039", "mm_4x4": "419cf4e1cc813892", "mv": "58151ca2f4d6d716",
    "solve": "d478ad765f0e1a57", "eigh": "25506bc68bee9e62", "inv": "e17680144fe58291", "cholesky": "1ff11ec54cbcaf93",
}


def _digest(t: torch.Tensor) -> str:
    return hashlib.sha256(t.contiguous().numpy().tobytes()).hexdigest()[:16]


@needs_x86
def test_the_session_runs_mkl_with_the_intel_path_library():
    assert numerics_mkl.is_active()
    assert numerics_mkl.ENV_RESTARTED not in os.environ  # a restart's marker is not for the children
    assert numerics_mkl.problem() is None
    assert numerics.describe()["mkl_path"] == "intel"


@needs_x86
@pytest.mark.skipif(torch.__version__.split("+")[0] != "2.13.0", reason="the known bits are torch 2.13.0's MKL's")
def test_vendor_sensitive_ops_give_the_bits_of_mkls_intel_kernels():
    assert {name: _digest(t) for name, t in _vendor_sensitive_ops().items()} == INTEL_MKL


def _python(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def _env_without_library(**extra: str) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), **extra}
    env["LD_PRELOAD"] = numerics_mkl.preload_without(env.get("LD_PRELOAD", ""))
    return env


@needs_x86
def test_a_process_started_without_the_library_is_refused_the_reproducible_mode():
    # LHGS_MKL_RESTARTED stands for a restart that already happened: nothing starts it again.
    done = _python("from lhgs import numerics; numerics.check('reproducible')",
                   _env_without_library(**{numerics_mkl.ENV_RESTARTED: "1"}))
    assert done.returncode != 0
    assert "NumericsError" in done.stderr and "LD_PRELOAD=" in done.stderr and "python -m lhgs" in done.stderr


@needs_x86
def test_the_command_line_starts_again_with_the_library():
    code = ("import sys; from lhgs import numerics_mkl; from lhgs.cli import main; sys.argv = ['lhgs', 'list']; "
            "code = main(); print('intel path:', numerics_mkl.is_active()); sys.exit(code)")
    done = _python(code, _env_without_library())
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "intel path: True"


def test_a_native_child_gets_mkls_own_dispatch_and_keeps_the_users_preloads(monkeypatch):
    lib = numerics_mkl.library()
    monkeypatch.setenv("LD_PRELOAD", numerics_mkl.preload_with("/opt/user/libmine.so", lib))
    assert os.environ["LD_PRELOAD"].split() == [str(lib), "/opt/user/libmine.so"]
    with numerics.for_children("native"):
        assert os.environ["LD_PRELOAD"] == "/opt/user/libmine.so"
    with numerics.for_children("reproducible"):
        assert os.environ["LD_PRELOAD"].split()[0] == str(lib)
    assert numerics_mkl.preload_with(str(lib), lib) == str(lib)  # never listed twice
    monkeypatch.setenv("LD_PRELOAD", str(lib))
    with numerics.for_children("native"):
        assert "LD_PRELOAD" not in os.environ
