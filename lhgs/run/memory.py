"""Peak resident memory of one run inside a longer process (a sweep runs many in one): Linux
lets a process reset its high-water mark (``/proc/self/clear_refs``, value 5) and read it back
(``VmHWM`` in ``/proc/self/status``). Elsewhere the process-wide peak is the fallback, an upper
bound for every run after the first."""

from __future__ import annotations

import resource
from pathlib import Path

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
