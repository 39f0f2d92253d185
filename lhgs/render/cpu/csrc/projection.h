// CPU EWA projection of 3D Gaussians through pinhole cameras, forward and backward
// (float32 or float64). The autograd wrapper and input checks are lhgs/render/cpu/projection.py.
#pragma once

#include <torch/extension.h>

#include <vector>

namespace lhgs {

// Returns (means2d [C,N,2], conics [C,N,3], depths [C,N], radii [C,N,2] int32,
// opacities [C,N], compensations [C,N], empty unless antialiased). Culled entries have
// zero means2d, conics, depths and radii, as the torch projection leaves them.
std::vector<torch::Tensor> project_fwd(const torch::Tensor& means, const torch::Tensor& quats,
                                       const torch::Tensor& scales, const torch::Tensor& opacities,
                                       const torch::Tensor& viewmats, const torch::Tensor& Ks, int64_t width,
                                       int64_t height, double near_plane, double far_plane, double eps2d,
                                       bool antialiased);

// Given the forward's radii and compensations and the output gradients, returns
// (v_means [N,3], v_quats [N,4], v_scales [N,3], v_opacities [N], v_viewmats [C,4,4],
// empty unless viewmats_grad). Culled entries only pass their opacity gradient on.
std::vector<torch::Tensor> project_bwd(const torch::Tensor& means, const torch::Tensor& quats,
                                       const torch::Tensor& scales, const torch::Tensor& opacities,
                                       const torch::Tensor& viewmats, const torch::Tensor& Ks,
                                       const torch::Tensor& radii, const torch::Tensor& compensations,
                                       const torch::Tensor& v_means2d, const torch::Tensor& v_conics,
                                       const torch::Tensor& v_depths, const torch::Tensor& v_opacities,
                                       int64_t width, int64_t height, double near_plane, double far_plane,
                                       double eps2d, bool antialiased, bool viewmats_grad);

}  // namespace lhgs
