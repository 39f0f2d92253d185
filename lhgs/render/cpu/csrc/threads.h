// The team size of every parallel region of the kernels, set from Python (lhgs.numerics)
// apart from torch's own intra-op threads: torch's reductions depend on its thread count,
// so a reproducible run holds that count fixed, while these kernels give the same bits at
// any count (see raster_bwd.cpp) and may use every core.
#pragma once

#include <omp.h>

#include <cstdint>

namespace lhgs {

// 0 means OpenMP's default team size (torch.set_num_threads sets it too).
inline int& kernel_threads_setting() {
  static int n = 0;
  return n;
}

inline int kernel_threads() {
  const int n = kernel_threads_setting();
  return n > 0 ? n : omp_get_max_threads();
}

inline void set_kernel_threads(int64_t n) { kernel_threads_setting() = static_cast<int>(n > 0 ? n : 0); }

}  // namespace lhgs
