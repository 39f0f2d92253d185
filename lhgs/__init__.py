"""lhgs: an evaluation and ablation harness for LighthouseGS on one shared renderer."""

import os as _os
import sys as _sys

# Numba's parallel kernels (SH colours, normals, the init's steps) run between torch ops, whose
# OpenMP workers keep spinning for a while after each op. Numba's default TBB layer then
# competes with them for the cores: on 2 cores the SH backward took twice its own time after a
# torch op. Its OpenMP layer does not, so it is tried first; a user's own setting wins.
_LAYERS = "omp tbb workqueue"
if "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    _os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = _LAYERS
    if "numba" in _sys.modules:  # imported before lhgs: its config has already read the environment
        _sys.modules["numba"].config.THREADING_LAYER_PRIORITY = _LAYERS.split()

# The numerics mode (lhgs.numerics) pins the instruction set of torch, MKL, oneDNN, numba, NumPy
# and OpenCV through variables they read on first use: set here, before any of them is imported.
from lhgs import numerics as _numerics  # noqa: E402

_numerics.select(_numerics.active())

__version__ = "0.1.0"
