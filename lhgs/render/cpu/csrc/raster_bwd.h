#pragma once

#include "raster_common.h"

namespace lhgs {

// Forward state and output gradients the backward pass reads, all image-major.
struct BackwardInputs {
  const float* transmittance;  // [C, H, W] final T from the forward pass
  const int32_t* last_ids;     // [C, H, W] last contributing isect, -1 if none
  const float* v_colors;       // [C, H, W, D]
  const float* v_alphas;       // [C, H, W]
};

// Returns (v_means2d [C,N,2], v_conics [C,N,3], v_colors [C,N,D], v_opacities [C,N],
// absgrad [C,N,2], empty unless absgrad): sum over pixels of |dL/dmeans2d| per component.
std::vector<torch::Tensor> rasterize_bwd(const torch::Tensor& means2d, const torch::Tensor& conics,
                                         const torch::Tensor& colors, const torch::Tensor& opacities,
                                         const c10::optional<torch::Tensor>& backgrounds, int64_t width,
                                         int64_t height, int64_t tile_size, const torch::Tensor& offsets,
                                         const torch::Tensor& flatten_ids, const torch::Tensor& transmittance,
                                         const torch::Tensor& last_ids, const torch::Tensor& v_render_colors,
                                         const torch::Tensor& v_render_alphas, bool absgrad);

}  // namespace lhgs
