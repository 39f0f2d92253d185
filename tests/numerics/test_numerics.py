"""The reproducible numerics mode: every layer pinned to x86-64-v3, results independent of the
kernels' thread count, and (on an AVX-512 host) equal to a run where AVX-512 does not exist."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
import torch

from lhgs import numerics
from lhgs.errors import ConfigError
from lhgs.render.cpu import extension as cpu_extension
from tests.fixtures.numerics_run import short_run
from tests.fixtures.train_scenes import smoke_capture

ROOT = Path(__file__).resolve().parents[2]
X86_V3 = numerics.isa_level() == "x86-64-v3"
AVX512 = "avx512f" in numerics.cpu_flags()
needs_x86 = pytest.mark.skipif(not X86_V3, reason="the pinned level checked here is x86-64-v3")


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return smoke_capture(tmp_path_factory.mktemp("capture"), frames=12, width=48, height=36)


@pytest.fixture(scope="module")
def reference_run(capture, tmp_path_factory):
    """The short run in this (reproducible) process, at every usable core."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("LHGS_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        return short_run(capture, tmp_path_factory.mktemp("runs") / "here")


def _child_env(tmp_path: Path, **extra: str) -> dict[str, str]:
    # A fresh init cache, so the child computes its own scaffold rather than reading ours.
    env = {**os.environ, "LHGS_CACHE_DIR": str(tmp_path / "child_cache"), "PYTHONPATH": str(ROOT), **extra}
    return env


def _child_run(prefix: list[str], capture: Path, out: Path, env: dict[str, str], timeout: int,
               overrides: tuple[str, ...] = ()) -> dict:
    command = [*prefix, sys.executable, "-m", "tests.fixtures.numerics_run", str(capture), str(out), *overrides]
    done = subprocess.run(command,
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_test_session_computes_in_the_reproducible_mode():
    assert numerics.active() == "reproducible"
    numerics.check("reproducible")
    with pytest.raises(numerics.NumericsError, match="LHGS_NUMERICS=native"):
        numerics.check("native")


@needs_x86
def test_torch_reports_the_pinned_cpu_capability():
    assert torch.backends.cpu.get_cpu_capability() == "AVX2"
    assert os.environ["MKL_CBWR"].startswith("AVX2") and os.environ["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert "X86_V4" in os.environ["NPY_DISABLE_CPU_FEATURES"]


@needs_x86
def test_the_loaded_extension_is_the_fixed_level_build():
    module = cpu_extension.load()
    assert "x86_64_v3" in module.__name__ and "native" not in module.__name__
    assert "-march=x86-64-v3" in cpu_extension.compile_flags() and "-march=native" not in cpu_extension.compile_flags()
    objdump = shutil.which("objdump")
    if objdump:  # no instruction of the binary touches a 512-bit register
        asm = subprocess.run([objdump, "-d", "--no-show-raw-insn", module.__file__], capture_output=True,
                             text=True).stdout
        assert "ymm" in asm and "zmm" not in asm


@needs_x86
def test_numba_compiles_for_the_pinned_cpu():
    assert numba.config.CPU_NAME == "haswell" and "+avx2" in numba.config.CPU_FEATURES

    @numba.njit
    def axpy(a, x, y):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = a * x[i] + y[i]
        return out

    axpy(2.0, np.ones(64, np.float32), np.ones(64, np.float32))
    asm = axpy.inspect_asm(axpy.signatures[0])
    assert "ymm" in asm and "zmm" not in asm


def test_native_and_reproducible_builds_have_their_own_names():
    assert cpu_extension.build_name("native") != cpu_extension.build_name("reproducible")
    assert "-march=native" in cpu_extension.compile_flags("native")


def test_each_checkout_of_the_sources_builds_in_its_own_folder(monkeypatch, tmp_path):
    here = cpu_extension.build_folder("reproducible")
    assert here.name.startswith(cpu_extension.build_name("reproducible"))
    assert cpu_extension.build_folder("reproducible") == here  # stable, so a checkout reuses its build
    monkeypatch.setattr(cpu_extension, "CSRC", tmp_path / "other_checkout" / "csrc")
    other = cpu_extension.build_folder("reproducible")
    assert other != here and other.parent == here.parent


def test_a_lock_left_by_a_killed_build_does_not_block_the_next(tmp_path):
    from torch.utils.file_baton import FileBaton

    (tmp_path / "lock").touch()  # what torch's builder leaves when its process is killed
    with cpu_extension.build_guard(tmp_path):
        assert FileBaton(str(tmp_path / "lock")).try_acquire()  # torch's build goes ahead
        with open(tmp_path / "build.flock") as other, pytest.raises(BlockingIOError):
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a second builder waits its turn
    with open(tmp_path / "build.flock") as other:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released on leaving


def test_the_command_line_asks_for_a_mode_with_set():
    assert numerics.mode_of_argv(["train", "c", "--set", "numerics=native"]) == "native"
    assert numerics.mode_of_argv(["train", "c", "--set", 'numerics="reproducible"']) == "reproducible"
    assert numerics.mode_of_argv(["train", "c", "--set", "steps=3"]) is None


def test_children_get_the_mode_and_this_process_keeps_its_own():
    before = dict(os.environ)
    with numerics.for_children("native"):
        assert os.environ["LHGS_NUMERICS"] == "native" and "ATEN_CPU_CAPABILITY" not in os.environ
    assert dict(os.environ) == before


def test_environment_records_the_numerics(capture, reference_run, tmp_path):
    from lhgs.run.environment import environment

    env = environment()["numerics"]
    assert env["mode"] == "reproducible" and env["torch_threads"] == numerics.TORCH_THREADS
    assert {"isa", "cpu_model", "cpu_flags_sha", "kernel_threads", "kernel_build"} <= set(env)


def test_a_run_is_identical_at_one_and_two_kernel_threads(capture, reference_run, tmp_path, monkeypatch):
    monkeypatch.setenv("LHGS_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("LHGS_THREADS", "1")
    one = short_run(capture, tmp_path / "one")
    monkeypatch.setenv("LHGS_THREADS", "2")
    two = short_run(capture, tmp_path / "two")
    assert one == two
    assert one == reference_run


def test_an_accumulating_index_adds_in_one_order():
    # The backward of x[idx] with repeated indices, far above torch's grain size (32768), at two
    # threads: the atomics of torch's parallel kernel would add in the threads' order (what made
    # GeoGaussian's neighbourhood terms differ run to run); the reproducible mode runs it serially.
    numerics.apply_runtime()
    assert torch.are_deterministic_algorithms_enabled() and torch.get_num_threads() == numerics.TORCH_THREADS
    assert not torch.utils.deterministic.fill_uninitialized_memory  # its NaN fills cost 4 % of a step
    g = torch.Generator().manual_seed(0)
    idx = torch.randint(0, 50, (400_000,), generator=g)
    weights = torch.rand(400_000, 3, generator=g) * 1e3

    def grad() -> bytes:
        x = torch.zeros(50, 3, requires_grad=True)
        (x[idx] * weights).sum().backward()
        return x.grad.numpy().tobytes()

    first = grad()
    assert all(grad() == first for _ in range(5))


def test_a_sweep_refuses_to_mix_modes(tmp_path):
    from lhgs.cli import main

    grid = tmp_path / "mixed.toml"
    grid.write_text('name = "mixed"\nprofile = "smoke"\n[grid]\nmethod = ["3dgs"]\n'
                    'numerics = ["reproducible", "native"]\n[[scene]]\nroom = "playroom"\n')
    assert main(["sweep", str(grid), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_a_report_refuses_to_mix_modes(tmp_path):
    from lhgs.report.collect import Row, one_numerics_mode

    rows = [Row("s", 0, "a", "x", 0, "r1", "done", numerics="reproducible"),
            Row("s", 1, "b", "x", 0, "r2", "done", numerics="native")]
    with pytest.raises(ConfigError, match="mix modes native and reproducible"):
        one_numerics_mode(rows, "s")
    assert one_numerics_mode(rows[:1], "s") == "reproducible"


@pytest.mark.slow
@pytest.mark.skipif(not (X86_V3 and AVX512), reason="needs an AVX-512 host to tell the modes apart")
def test_a_native_run_differs_from_a_reproducible_one(capture, reference_run, tmp_path):
    native = _child_run([], capture, tmp_path / "native", _child_env(tmp_path, LHGS_NUMERICS="native"), timeout=900,
                        overrides=("numerics=native",))
    assert native["ids"]["numerics"] == "native"
    differ = [k for k in reference_run if k != "ids" and native[k] != reference_run[k]]
    assert differ, "the AVX-512 build and dispatch gave the reproducible run's bits"


QEMU = shutil.which("qemu-x86_64")


@pytest.mark.slow
@pytest.mark.skipif(not (X86_V3 and AVX512 and QEMU), reason="needs an AVX-512 host and qemu-user to hide AVX-512")
def test_a_reproducible_run_equals_one_where_avx512_is_hidden(capture, reference_run, tmp_path):
    # qemu's user-mode emulator of a Haswell CPU: CPUID reports no AVX-512 to torch, MKL, oneDNN,
    # NumPy, numba and the kernel, as on an AVX2-only machine.
    hidden = _child_run([QEMU, "-cpu", "Haswell"], capture, tmp_path / "hidden", _child_env(tmp_path), timeout=1800)
    assert hidden == reference_run


@pytest.mark.slow
@pytest.mark.skipif(not (X86_V3 and QEMU), reason="needs qemu-user to emulate a CPU of another vendor")
def test_a_reproducible_run_equals_one_on_an_emulated_cpu_of_another_vendor(capture, reference_run, tmp_path):
    # MKL picks its code by the CPU's vendor (lhgs.numerics_mkl): an Intel host emulates an AMD
    # EPYC, any other host an Intel Haswell, both AVX2 + FMA. Without the library they differ.
    model = "EPYC" if numerics.cpu_vendor() == "GenuineIntel" else "Haswell"
    other = _child_run([QEMU, "-cpu", model], capture, tmp_path / "other", _child_env(tmp_path), timeout=1800)
    assert other == reference_run
