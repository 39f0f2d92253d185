// Raw views of the projection's input tensors, shared by its forward and backward passes.
#pragma once

#include <torch/extension.h>

#include <vector>

#include "projection_math.h"

namespace lhgs::proj {

template <typename T>
struct Inputs {
  const T* means;      // [N, 3] world, metres
  const T* quats;      // [N, 4] (w, x, y, z), any norm
  const T* scales;     // [N, 3] metres
  const T* opacities;  // [N]
  const T* viewmats;   // [C, 4, 4] world-to-camera
  const T* Ks;         // [C, 3, 3] pixels
  int64_t N, C;
  Settings settings;

  // The Python wrapper validates shapes and dtypes with user-facing messages; these
  // checks only guard the raw pointer arithmetic.
  static Inputs of(const torch::Tensor& means, const torch::Tensor& quats, const torch::Tensor& scales,
                   const torch::Tensor& opacities, const torch::Tensor& viewmats, const torch::Tensor& Ks,
                   const Settings& settings) {
    const int64_t N = means.size(0), C = viewmats.size(0);
    const std::vector<std::pair<const torch::Tensor*, std::vector<int64_t>>> expected = {
        {&means, {N, 3}}, {&quats, {N, 4}}, {&scales, {N, 3}}, {&opacities, {N}}, {&viewmats, {C, 4, 4}},
        {&Ks, {C, 3, 3}}};
    for (const auto& [t, shape] : expected) {
      TORCH_CHECK(t->scalar_type() == means.scalar_type() && t->is_contiguous() && t->sizes() == shape,
                  "project_cpu: inputs must be contiguous tensors of one dtype with matching shapes");
    }
    return {means.data_ptr<T>(), quats.data_ptr<T>(), scales.data_ptr<T>(), opacities.data_ptr<T>(),
            viewmats.data_ptr<T>(), Ks.data_ptr<T>(), N, C, settings};
  }

  std::vector<Camera<T>> cameras() const {
    std::vector<Camera<T>> out;
    out.reserve(C);
    for (int64_t c = 0; c < C; ++c) out.emplace_back(viewmats + 16 * c, Ks + 9 * c, settings);
    return out;
  }
};

}  // namespace lhgs::proj
