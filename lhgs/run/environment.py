"""What a result depends on besides its config: code version, library versions, machine.

Every lookup degrades to None instead of raising: a missing git binary or an exported source
tree must not stop a run from starting.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import torch

import lhgs
from lhgs import numerics

# Distribution names whose versions change numbers in results. gsplat is looked up by its
# metadata only: importing it would load its CUDA extension machinery.
_PACKAGES = ("torch", "numpy", "kornia", "gsplat")
# Set for a sweep's local workers (lhgs.sweep.executor): how many runs share the machine.
CONCURRENT_RUNS = "LHGS_CONCURRENT_RUNS"


def environment(device: str | torch.device | None = None) -> dict[str, Any]:
    """Git state, versions, machine and device of this process.

    ``device`` is the device the run computes on; None means the first CUDA device if one is
    available, else the CPU. The ``device`` entry is "cpu" or the CUDA device's name.
    """
    sha, dirty = git_state(Path(lhgs.__file__).resolve().parent.parent)
    return {
        "git_sha": sha,
        "git_dirty": dirty,
        "python": platform.python_version(),
        **{f"{name}_version": package_version(name) for name in _PACKAGES},
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "cpu_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "concurrent_runs": concurrent_runs(),
        "numerics": numerics.describe(),
        "device": device_name(device),
        "cuda_version": torch.version.cuda,
    }


def concurrent_runs() -> int | None:
    """How many runs share the machine with this one, itself included, as a sweep's executor tells
    its workers (1 for a run alone; None where it is unknown, as on Ray, which says "unknown").
    Its seconds grow with it."""
    value = os.environ.get(CONCURRENT_RUNS)
    if value is None:
        return 1
    return int(value) if value.isdigit() and int(value) > 0 else None


def package_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def device_name(device: str | torch.device | None = None) -> str:
    """"cpu", or the CUDA device's name (for example "NVIDIA H100 80GB HBM3")."""
    if device is None:
        device = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(device)
    if device.type != "cuda":
        return device.type
    try:
        return torch.cuda.get_device_name(device)
    except Exception:  # noqa: BLE001 - a broken driver must not stop the run; say what was asked
        return str(device)


def git_state(root: Path) -> tuple[str | None, bool | None]:
    """(commit sha, tree has changes) of the git checkout whose top level is ``root``.

    (None, None) if ``root`` is not the top of a checkout (for example an installed package
    inside some other repository) or git is unavailable. Untracked, non-ignored files count as
    changes: a new source file changes behaviour as much as an edited one.
    """
    if shutil.which("git") is None:
        return None, None
    top = _git(root, "rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != Path(root).resolve():
        return None, None
    sha = _git(root, "rev-parse", "HEAD")
    status = _git(root, "status", "--porcelain")
    return sha, (None if status is None else status != "")


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None
