#pragma once

#include "raster_common.h"

namespace lhgs {

// Where the forward pass writes, all image-major.
struct ForwardOutputs {
  float* colors;          // [C, H, W, D]
  float* alphas;          // [C, H, W] (1 - T)
  float* transmittance;   // [C, H, W] final T, kept for the backward pass: 1 - alpha loses
                          // the digits of T that the backward replay divides by
  int32_t* last_ids;      // [C, H, W] isect index of the last contributing Gaussian, -1 if none
  int64_t* evaluations;   // [C*TH*TW] reference-traversal pair counts, or nullptr
};

// Returns (render_colors [C,H,W,D], render_alphas [C,H,W,1], final T [C,H,W],
// last_ids [C,H,W] int32, evaluations [C] int64, empty unless count_evaluations).
std::vector<torch::Tensor> rasterize_fwd(const torch::Tensor& means2d, const torch::Tensor& conics,
                                         const torch::Tensor& colors, const torch::Tensor& opacities,
                                         const c10::optional<torch::Tensor>& backgrounds,
                                         int64_t width, int64_t height, int64_t tile_size,
                                         const torch::Tensor& offsets, const torch::Tensor& flatten_ids,
                                         bool count_evaluations);

}  // namespace lhgs
