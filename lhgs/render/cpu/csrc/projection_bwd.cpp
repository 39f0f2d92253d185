// Projection backward, derived by hand from the forward in projection_math.h (gsplat's
// fully_fused_projection_bwd follows the same chain). Per Gaussian it recomputes the
// forward of every camera that kept it, pulls the output gradients back to the
// camera-frame mean and covariance, sums them over cameras in camera order, and only
// then goes through the world covariance to scales and the quaternion.
//
// Camera-pose gradients are sums over Gaussians: each fixed-size chunk of Gaussians
// writes its own partial sums, reduced afterwards in chunk order, so the result does not
// depend on the thread count or the schedule.
#include "projection.h"
#include "threads.h"

#include <optional>
#include <vector>

#include "projection_inputs.h"
#include "projection_math.h"

namespace lhgs {
namespace {

using proj::Camera;
using proj::Footprint;
using proj::Mat3;

// Gaussians per chunk of the pose-gradient reduction: large enough that the per-chunk
// buffers stay small, small enough to balance two to a few dozen threads.
constexpr int64_t kChunk = 1024;
// Per camera and chunk: dL/d viewmat[:3, :4], row-major (rows of W with t_r last).
constexpr int64_t kPoseGrads = 12;

template <typename T>
struct OutputGrads {
  const T* means2d;    // [C, N, 2]
  const T* conics;     // [C, N, 3]
  const T* depths;     // [C, N]
  const T* opacities;  // [C, N]
};

// dL/d(camera-frame mean) and dL/d(camera-frame covariance, symmetric) of one kept pair.
template <typename T>
struct CameraFrameGrads {
  T v_p[3];
  Mat3<T> v_cov_c;
};

// v_comp is dL/d compensation (0 when classic).
template <typename T>
CameraFrameGrads<T> footprint_vjp(const Camera<T>& cam, const Footprint<T>& f, const T* v_mean2d,
                                  const T* v_conic, T v_depth, T v_comp, bool antialiased) {
  // conic = (c, -b, a) / det on the dilated covariance.
  const T det2 = f.det * f.det;
  T va = v_conic[2] / f.det, vb = -v_conic[1] / f.det, vc = v_conic[0] / f.det;
  T v_det = -(v_conic[0] * f.c - v_conic[1] * f.b + v_conic[2] * f.a) / det2;
  T va0 = 0, vc0 = 0;
  if (antialiased) {  // comp = sqrt(det_orig / det), > 0 for every kept Gaussian
    const T v_ratio = v_comp * T(0.5) / f.comp;
    const T v_det_orig = v_ratio / f.det;
    v_det -= v_ratio * f.det_orig / det2;
    va0 += v_det_orig * f.c0, vc0 += v_det_orig * f.a0, vb -= 2 * f.b * v_det_orig;
  }
  va += v_det * f.c, vc += v_det * f.a, vb -= 2 * f.b * v_det;
  va0 += va, vc0 += vc;  // the dilation adds a constant
  const T g01 = T(0.5) * vb;  // b averages the two off-diagonal entries

  // cov2d = J cov_c J^T with G = dL/dcov2d: dL/dcov_c = J^T G J, dL/dJ = 2 G J cov_c.
  CameraFrameGrads<T> out;
  const T cols[3][2] = {{f.J00, 0}, {0, f.J11}, {f.J02, f.J12}};  // columns of J
  for (int k = 0; k < 3; ++k) {
    const T g0 = cols[k][0] * va0 + cols[k][1] * g01, g1 = cols[k][0] * g01 + cols[k][1] * vc0;
    for (int l = 0; l < 3; ++l) out.v_cov_c(k, l) = g0 * cols[l][0] + g1 * cols[l][1];
  }
  const T v_J00 = 2 * (va0 * f.JS[0][0] + g01 * f.JS[1][0]), v_J02 = 2 * (va0 * f.JS[0][2] + g01 * f.JS[1][2]);
  const T v_J11 = 2 * (g01 * f.JS[0][1] + vc0 * f.JS[1][1]), v_J12 = 2 * (g01 * f.JS[0][2] + vc0 * f.JS[1][2]);

  // J = [[fx/z, 0, -fx u/z], [0, fy/z, -fy v/z]], u = clamp(x/z), v = clamp(y/z).
  const T z = f.z, x = f.p[0], y = f.p[1];
  T vx = cam.fx / z * v_mean2d[0], vy = cam.fy / z * v_mean2d[1];
  T vz = v_depth - (cam.fx * x * v_mean2d[0] + cam.fy * y * v_mean2d[1]) / (z * z);
  vz -= (v_J00 * f.J00 + v_J02 * f.J02 + v_J11 * f.J11 + v_J12 * f.J12) / z;
  if (f.u_free) {
    const T v_u = -cam.fx / z * v_J02;
    vx += v_u / z, vz -= v_u * f.u / z;
  }
  if (f.v_free) {
    const T v_v = -cam.fy / z * v_J12;
    vy += v_v / z, vz -= v_v * f.v / z;
  }
  out.v_p[0] = vx, out.v_p[1] = vy, out.v_p[2] = vz;
  return out;
}

// dL/dquat from dL/dR through the rotation formula and F.normalize.
template <typename T>
void quat_vjp(const proj::WorldShape<T>& shape, const Mat3<T>& vR, T* v_quat) {
  const T w = shape.unit_quat[0], x = shape.unit_quat[1], y = shape.unit_quat[2], z = shape.unit_quat[3];
  const T vu[4] = {
      2 * (-z * vR(0, 1) + y * vR(0, 2) + z * vR(1, 0) - x * vR(1, 2) - y * vR(2, 0) + x * vR(2, 1)),
      2 * (y * vR(0, 1) + z * vR(0, 2) + y * vR(1, 0) - 2 * x * vR(1, 1) - w * vR(1, 2) + z * vR(2, 0) +
           w * vR(2, 1) - 2 * x * vR(2, 2)),
      2 * (-2 * y * vR(0, 0) + x * vR(0, 1) + w * vR(0, 2) + x * vR(1, 0) + z * vR(1, 2) - w * vR(2, 0) +
           z * vR(2, 1) - 2 * y * vR(2, 2)),
      2 * (-2 * z * vR(0, 0) - w * vR(0, 1) + x * vR(0, 2) + w * vR(1, 0) - 2 * z * vR(1, 1) + y * vR(1, 2) +
           x * vR(2, 0) + y * vR(2, 1)),
  };
  // q / max(|q|, eps): the radial part drops out unless the floor is active.
  const bool floored = shape.quat_norm <= T(proj::kNormEps);
  const T radial = floored ? T(0) : w * vu[0] + x * vu[1] + y * vu[2] + z * vu[3];
  for (int k = 0; k < 4; ++k) v_quat[k] = (vu[k] - shape.unit_quat[k] * radial) / shape.quat_norm;
}

template <typename T>
struct ParamGrads {
  T* means;      // [N, 3]
  T* quats;      // [N, 4]
  T* scales;     // [N, 3]
  T* opacities;  // [N]
  double* pose;  // [chunks, C, kPoseGrads] or nullptr
};

template <typename T>
void backward_gaussian(const proj::Inputs<T>& in, const std::vector<Camera<T>>& cameras, const int32_t* radii,
                       const T* comps, const OutputGrads<T>& v, int64_t n, const ParamGrads<T>& out,
                       double* pose) {
  const bool aa = in.settings.antialiased;
  const T* mean = in.means + 3 * n;
  const T o = in.opacities[n];
  std::optional<proj::WorldShape<T>> shape;  // built for the first camera that kept the Gaussian
  T v_mean[3] = {0, 0, 0}, v_o = 0;
  Mat3<T> v_cov{};
  for (int64_t c = 0; c < in.C; ++c) {
    const int64_t i = c * in.N + n;
    v_o += v.opacities[i] * (aa ? comps[i] : T(1));  // the opacity output is never masked
    if (radii[2 * i] == 0 && radii[2 * i + 1] == 0) continue;
    if (!shape) shape.emplace(in.quats + 4 * n, in.scales + 3 * n);
    const Camera<T>& cam = cameras[c];
    const auto f = proj::project(cam, mean, shape->cov, o, in.settings);
    const auto g = footprint_vjp(cam, f, v.means2d + 2 * i, v.conics + 3 * i, v.depths[i], v.opacities[i] * o, aa);
    for (int j = 0; j < 3; ++j)
      v_mean[j] += cam.W(0, j) * g.v_p[0] + cam.W(1, j) * g.v_p[1] + cam.W(2, j) * g.v_p[2];
    const Mat3<T> v_cov_cam = mul_tn(cam.W, mul(g.v_cov_c, cam.W));
    for (int k = 0; k < 9; ++k) v_cov.m[k] += v_cov_cam.m[k];
    if (pose) {  // p = W mean + t and cov_c = W cov W^T
      const Mat3<T> v_W = mul(g.v_cov_c, mul(cam.W, shape->cov));
      double* acc = pose + c * kPoseGrads;
      for (int r = 0; r < 3; ++r) {
        for (int k = 0; k < 3; ++k) acc[4 * r + k] += g.v_p[r] * mean[k] + 2 * v_W(r, k);
        acc[4 * r + 3] += g.v_p[r];
      }
    }
  }
  T v_scale[3] = {0, 0, 0}, v_quat[4] = {0, 0, 0, 0};
  if (shape) {  // cov = M M^T, M = R diag(s)
    const Mat3<T> v_M = mul(v_cov, shape->M);
    Mat3<T> v_R;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) {
        v_R(r, k) = 2 * v_M(r, k) * in.scales[3 * n + k];
        v_scale[k] += 2 * v_M(r, k) * shape->R(r, k);
      }
    quat_vjp(*shape, v_R, v_quat);
  }
  for (int k = 0; k < 3; ++k) out.means[3 * n + k] = v_mean[k], out.scales[3 * n + k] = v_scale[k];
  for (int k = 0; k < 4; ++k) out.quats[4 * n + k] = v_quat[k];
  out.opacities[n] = v_o;
}

template <typename T>
void backward_all(const proj::Inputs<T>& in, const int32_t* radii, const T* comps, const OutputGrads<T>& v,
                  const ParamGrads<T>& out) {
  const std::vector<Camera<T>> cameras = in.cameras();
  const int64_t n_chunks = (in.N + kChunk - 1) / kChunk;
#pragma omp parallel for schedule(dynamic, 1) num_threads(kernel_threads())
  for (int64_t chunk = 0; chunk < n_chunks; ++chunk) {
    double* pose = out.pose ? out.pose + chunk * in.C * kPoseGrads : nullptr;
    for (int64_t n = chunk * kChunk; n < std::min(in.N, (chunk + 1) * kChunk); ++n)
      backward_gaussian(in, cameras, radii, comps, v, n, out, pose);
  }
}

// Sums the chunks' pose gradients [chunks, C, 12] in chunk order into [C, 4, 4].
torch::Tensor reduce_pose(const torch::Tensor& pose, c10::ScalarType dtype) {
  const int64_t n_chunks = pose.size(0), C = pose.size(1);
  auto total = torch::zeros({C, 4, 4}, pose.options());
  const double* src = pose.data_ptr<double>();
  double* dst = total.data_ptr<double>();
  for (int64_t chunk = 0; chunk < n_chunks; ++chunk)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t k = 0; k < kPoseGrads; ++k) dst[16 * c + k] += src[(chunk * C + c) * kPoseGrads + k];
  return total.to(dtype);
}

}  // namespace

std::vector<torch::Tensor> project_bwd(const torch::Tensor& means, const torch::Tensor& quats,
                                       const torch::Tensor& scales, const torch::Tensor& opacities,
                                       const torch::Tensor& viewmats, const torch::Tensor& Ks,
                                       const torch::Tensor& radii, const torch::Tensor& compensations,
                                       const torch::Tensor& v_means2d, const torch::Tensor& v_conics,
                                       const torch::Tensor& v_depths, const torch::Tensor& v_opacities,
                                       int64_t width, int64_t height, double near_plane, double far_plane,
                                       double eps2d, bool antialiased, bool viewmats_grad) {
  const proj::Settings settings{width, height, near_plane, far_plane, eps2d, antialiased};
  const int64_t C = viewmats.size(0), N = means.size(0);
  for (const auto* t : {&v_means2d, &v_conics, &v_depths, &v_opacities, &compensations})
    TORCH_CHECK(t->scalar_type() == means.scalar_type() && t->is_contiguous(),
                "project_bwd: gradients must be contiguous and of the inputs' dtype");
  TORCH_CHECK(radii.scalar_type() == torch::kInt32 && radii.is_contiguous() && radii.numel() == 2 * C * N,
              "project_bwd: radii must be contiguous int32 [C, N, 2]");
  TORCH_CHECK(!antialiased || compensations.numel() == C * N, "project_bwd: compensations must be [C, N]");
  auto v_means = torch::empty_like(means), v_quats = torch::empty_like(quats);
  auto v_scales = torch::empty_like(scales), v_opac = torch::empty_like(opacities);
  const int64_t n_chunks = (N + kChunk - 1) / kChunk;
  auto pose = torch::zeros({viewmats_grad ? n_chunks : 0, C, kPoseGrads}, means.options().dtype(torch::kFloat64));
  AT_DISPATCH_FLOATING_TYPES(means.scalar_type(), "project_bwd", [&] {
    const auto in = proj::Inputs<scalar_t>::of(means, quats, scales, opacities, viewmats, Ks, settings);
    const OutputGrads<scalar_t> v{v_means2d.data_ptr<scalar_t>(), v_conics.data_ptr<scalar_t>(),
                                  v_depths.data_ptr<scalar_t>(), v_opacities.data_ptr<scalar_t>()};
    backward_all(in, radii.data_ptr<int32_t>(), antialiased ? compensations.data_ptr<scalar_t>() : nullptr, v,
                 ParamGrads<scalar_t>{v_means.data_ptr<scalar_t>(), v_quats.data_ptr<scalar_t>(),
                                      v_scales.data_ptr<scalar_t>(), v_opac.data_ptr<scalar_t>(),
                                      viewmats_grad ? pose.data_ptr<double>() : nullptr});
  });
  return {v_means, v_quats, v_scales, v_opac, viewmats_grad ? reduce_pose(pose, means.scalar_type()) : torch::Tensor()};
}

}  // namespace lhgs
