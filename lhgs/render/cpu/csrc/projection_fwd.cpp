// Projection forward: one parallel loop over Gaussians; each builds its world covariance
// once and projects it into every camera.
#include "projection.h"
#include "threads.h"

#include <optional>

#include "projection_inputs.h"
#include "projection_math.h"

namespace lhgs {
namespace {

template <typename T>
struct ForwardOutputs {
  T* means2d;        // [C, N, 2]
  T* conics;         // [C, N, 3]
  T* depths;         // [C, N]
  int32_t* radii;    // [C, N, 2]
  T* opacities;      // [C, N]
  T* compensations;  // [C, N] or nullptr
};

template <typename T>
void write_culled(const ForwardOutputs<T>& out, int64_t i, T opacity) {
  for (int k = 0; k < 2; ++k) out.means2d[2 * i + k] = T(0), out.radii[2 * i + k] = 0;
  for (int k = 0; k < 3; ++k) out.conics[3 * i + k] = T(0);
  out.depths[i] = T(0);
  out.opacities[i] = opacity;
}

template <typename T>
void project_all(const proj::Inputs<T>& in, const ForwardOutputs<T>& out) {
  const std::vector<proj::Camera<T>> cameras = in.cameras();
#pragma omp parallel for schedule(static) num_threads(kernel_threads())
  for (int64_t n = 0; n < in.N; ++n) {
    const T* mean = in.means + 3 * n;
    std::optional<proj::WorldShape<T>> shape;  // built for the first camera that needs it
    for (int64_t c = 0; c < in.C; ++c) {
      const int64_t i = c * in.N + n;
      // Without compensation, a culled Gaussian has nothing to compute (its opacity output
      // is the input opacity, everything else zero): most out-of-view ones are found
      // before their covariance is built.
      if (!in.settings.antialiased) {
        T p[3];
        proj::to_camera(cameras[c], mean, p);
        if (!proj::in_depth_range(p[2], in.settings) ||
            proj::surely_off_image(cameras[c], p, in.quats + 4 * n, in.scales + 3 * n, in.settings)) {
          write_culled(out, i, in.opacities[n]);
          continue;
        }
      }
      if (!shape) shape.emplace(in.quats + 4 * n, in.scales + 3 * n);
      const auto f = proj::project(cameras[c], mean, shape->cov, in.opacities[n], in.settings);
      // Selects, not products with a 0/1 mask: a culled entry's values may be huge.
      for (int k = 0; k < 2; ++k) out.means2d[2 * i + k] = f.valid ? f.mean2d[k] : T(0);
      for (int k = 0; k < 3; ++k) out.conics[3 * i + k] = f.valid ? f.conic[k] : T(0);
      out.depths[i] = f.valid ? f.p[2] : T(0);
      out.radii[2 * i] = static_cast<int32_t>(f.valid ? f.radius[0] : T(0));
      out.radii[2 * i + 1] = static_cast<int32_t>(f.valid ? f.radius[1] : T(0));
      out.opacities[i] = f.opacity;
      if (out.compensations) out.compensations[i] = f.comp;
    }
  }
}

}  // namespace

std::vector<torch::Tensor> project_fwd(const torch::Tensor& means, const torch::Tensor& quats,
                                       const torch::Tensor& scales, const torch::Tensor& opacities,
                                       const torch::Tensor& viewmats, const torch::Tensor& Ks, int64_t width,
                                       int64_t height, double near_plane, double far_plane, double eps2d,
                                       bool antialiased) {
  const proj::Settings settings{width, height, near_plane, far_plane, eps2d, antialiased};
  const int64_t C = viewmats.size(0), N = means.size(0);
  const auto opts = means.options();
  auto means2d = torch::empty({C, N, 2}, opts), conics = torch::empty({C, N, 3}, opts);
  auto depths = torch::empty({C, N}, opts), opac = torch::empty({C, N}, opts);
  auto radii = torch::empty({C, N, 2}, opts.dtype(torch::kInt32));
  auto comps = torch::empty({antialiased ? C : 0, N}, opts);
  AT_DISPATCH_FLOATING_TYPES(means.scalar_type(), "project_fwd", [&] {
    const auto in = proj::Inputs<scalar_t>::of(means, quats, scales, opacities, viewmats, Ks, settings);
    project_all(in, ForwardOutputs<scalar_t>{
                        means2d.data_ptr<scalar_t>(), conics.data_ptr<scalar_t>(), depths.data_ptr<scalar_t>(),
                        radii.data_ptr<int32_t>(), opac.data_ptr<scalar_t>(),
                        antialiased ? comps.data_ptr<scalar_t>() : nullptr});
  });
  return {means2d, conics, depths, radii, opac, comps};
}

}  // namespace lhgs
