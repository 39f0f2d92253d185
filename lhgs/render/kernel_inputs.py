"""The one conversion every compiled kernel's inputs go through.

The C++ extension and the numba kernels read raw strided memory, so each input must be detached
(no autograd history to keep alive), contiguous and of the kernel's dtype. ``.float()`` and
``.contiguous()`` return the tensor itself when it already is so: no copy in the common case.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor


def kernel_tensors(*tensors: Tensor, dtype: torch.dtype = torch.float32) -> tuple[Tensor, ...]:
    """``tensors`` detached, contiguous, in ``dtype`` (shapes unchanged)."""
    return tuple(t.detach().to(dtype).contiguous() for t in tensors)


def kernel_arrays(*tensors: Tensor) -> list[np.ndarray]:
    """``tensors`` as float32 numpy arrays sharing the tensors' memory where no copy was needed."""
    return [t.numpy() for t in kernel_tensors(*tensors)]
