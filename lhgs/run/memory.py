"""Memory readings of this process: the peak resident memory of one run inside a longer process
(a sweep runs many in one: Linux lets a process reset its high-water mark,
``/proc/self/clear_refs`` value 5, and read it back, ``VmHWM`` in ``/proc/self/status``;
elsewhere the process-wide peak is the fallback, an upper bound for every run after the first),
the resident memory now, and the machine's physical memory."""

from __future__ import annotations

import functools
import os
import resource
from pathlib import Path

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096

_STATUS = Path("/proc/self/status")
_CLEAR = Path("/proc/self/clear_refs")


def reset_peak() -> None:
    try:
        _CLEAR.write_text("5")
    except OSError:
        pass


def peak_mb() -> float:
    """Peak resident memory (MiB) since the last ``reset_peak``, where the kernel tracks it."""
    try:
        for line in _STATUS.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0  # kB
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def resident_mb() -> float | None:
    """The process's resident memory now (MiB), where /proc tells it."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * _PAGE / 2**20
    except (OSError, ValueError, IndexError):
        return None


@functools.cache  # read once: the limit check asks every training step
def physical_memory_mb() -> float | None:
    try:
        return os.sysconf("SC_PHYS_PAGES") * _PAGE / 2**20
    except (ValueError, OSError, AttributeError):
        return None
