// Per-Gaussian EWA projection maths of the CPU projection, shared by its forward and
// backward passes (the backward recomputes the forward quantities instead of storing them).
//
// Numerics follow the torch projection (lhgs/render/camera/covariance.py, projection.py,
// footprint.py), which are gsplat 1.5.3's: same clamps, stand-ins and thresholds, and
// constants cast to the scalar type the way torch casts Python scalars.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace lhgs::proj {

// Row-major 3x3 matrices as plain arrays: m[3 * row + col].
template <typename T>
struct Mat3 {
  T m[9];
  T operator()(int r, int c) const { return m[3 * r + c]; }
  T& operator()(int r, int c) { return m[3 * r + c]; }
};

// A B, A^T B and A B^T.
template <typename T>
Mat3<T> mul(const Mat3<T>& A, const Mat3<T>& B) {
  Mat3<T> out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = A(i, 0) * B(0, j) + A(i, 1) * B(1, j) + A(i, 2) * B(2, j);
  return out;
}
template <typename T>
Mat3<T> mul_tn(const Mat3<T>& A, const Mat3<T>& B) {
  Mat3<T> out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = A(0, i) * B(0, j) + A(1, i) * B(1, j) + A(2, i) * B(2, j);
  return out;
}
template <typename T>
Mat3<T> mul_nt(const Mat3<T>& A, const Mat3<T>& B) {
  Mat3<T> out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = A(i, 0) * B(j, 0) + A(i, 1) * B(j, 1) + A(i, 2) * B(j, 2);
  return out;
}

// gsplat's constants, as footprint.py / projection.py hold them.
constexpr double kAlphaMin = 1.0 / 255.0;  // fainter splats are culled
constexpr double kMaxExtend = 3.33;        // radius cap in standard deviations
constexpr double kMaxRadiusPx = 16777216.0;  // 2^24: keeps the int32 cast of ceil() safe
constexpr double kFrustumMargin = 0.3;     // fraction of tan(fov/2) added to the Jacobian clamp
constexpr double kNormEps = 1e-12;         // F.normalize's floor on |q|

// Rotation of a quaternion (w, x, y, z) after F.normalize; `norm` receives the clamped |q|.
template <typename T>
Mat3<T> quat_to_rotmat(const T* q, T* norm, T* unit) {
  const T n = std::max(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), T(kNormEps));
  *norm = n;
  for (int k = 0; k < 4; ++k) unit[k] = q[k] / n;
  const T w = unit[0], x = unit[1], y = unit[2], z = unit[3];
  return Mat3<T>{{
      1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
  }};
}

// A Gaussian's world shape: rotation, M = R diag(scales) and covariance M M^T (metres^2).
template <typename T>
struct WorldShape {
  T quat_norm, unit_quat[4];
  Mat3<T> R, M, cov;

  WorldShape(const T* quat, const T* scales) {
    R = quat_to_rotmat(quat, &quat_norm, unit_quat);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) M(i, j) = R(i, j) * scales[j];
    cov = mul_nt(M, M);
  }
};

// Image size, clipping planes and dilation shared by every (camera, Gaussian) pair.
struct Settings {
  int64_t width, height;
  double near_plane, far_plane, eps2d;  // metres, metres, pixels^2
  bool antialiased;
};

// One pinhole camera: world-to-camera rotation W and translation t, intrinsics in pixels,
// and the widened frustum limits of x/z and y/z that clamp the Jacobian.
template <typename T>
struct Camera {
  Mat3<T> W;
  T t[3], fx, fy, cx, cy, u_lo, u_hi, v_lo, v_hi;

  Camera(const T* viewmat, const T* K, const Settings& s) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) W(i, j) = viewmat[4 * i + j];
      t[i] = viewmat[4 * i + 3];
    }
    fx = K[0], fy = K[4], cx = K[2], cy = K[5];
    // torch evaluates `0.15 * width / fx` as reciprocal(fx) * 0.15 width.
    const T margin_x = (T(1) / fx) * T(kFrustumMargin * 0.5 * static_cast<double>(s.width));
    const T margin_y = (T(1) / fy) * T(kFrustumMargin * 0.5 * static_cast<double>(s.height));
    u_lo = -(cx / fx + margin_x), u_hi = (T(s.width) - cx) / fx + margin_x;
    v_lo = -(cy / fy + margin_y), v_hi = (T(s.height) - cy) / fy + margin_y;
  }
};

// Everything the forward pass computes for one (camera, Gaussian) pair.
template <typename T>
struct Footprint {
  T p[3];          // camera-frame mean (OpenCV), metres
  Mat3<T> cov_c;   // camera-frame covariance, metres^2
  T z;             // depth used by the arithmetic: p[2], or 1 when outside [near, far]
  T u, v;          // x/z and y/z clamped to the widened frustum
  bool u_free, v_free;  // the clamp was inactive (gradient passes through x/z, y/z)
  T J00, J02, J11, J12;  // nonzero entries of the 2x3 perspective Jacobian
  T JS[2][3];      // J cov_c, kept for the backward pass
  T a0, b, c0;     // 2D covariance before dilation, pixels^2
  T a, c, det, det_orig;  // dilated diagonal and determinants
  T mean2d[2];     // pixels (before the cull mask)
  T conic[3];      // (a, b, c) of the inverse dilated covariance
  T comp;          // antialiasing compensation (1 when classic)
  T opacity;       // opacity the raster uses
  T radius[2];     // pixels, whole numbers
  bool valid;      // survives every cull
};

// Camera-frame position (OpenCV axes, metres) of a world point.
template <typename T>
void to_camera(const Camera<T>& cam, const T* mean, T* p) {
  for (int i = 0; i < 3; ++i)
    p[i] = cam.W(i, 0) * mean[0] + cam.W(i, 1) * mean[1] + cam.W(i, 2) * mean[2] + cam.t[i];
}

template <typename T>
bool in_depth_range(T z, const Settings& s) {
  return z >= T(s.near_plane) && z <= T(s.far_plane);
}

// A cheap, conservative version of the out-of-image cull, for an in-range Gaussian whose
// covariance has not been built yet. The image-plane variance along x is J_x cov_c J_x^T
// <= |J_x|^2 max(scale)^2 (the covariance's largest eigenvalue), so the radius is at most
// 3.33 sqrt(|J_x|^2 max(scale)^2 + eps2d) + 1 (the ceil); the bound gets 1 % + 2 px of
// slack for float rounding. Returns false whenever in doubt (then the full test decides),
// including quaternions so short that F.normalize's floor makes R non-orthonormal.
template <typename T>
bool surely_off_image(const Camera<T>& cam, const T* p, const T* quat, const T* scales, const Settings& s) {
  const double q2 = double(quat[0]) * quat[0] + double(quat[1]) * quat[1] + double(quat[2]) * quat[2] +
                    double(quat[3]) * quat[3];
  if (!(q2 > 1e-20)) return false;
  const double smax = std::max({std::abs(double(scales[0])), std::abs(double(scales[1])), std::abs(double(scales[2]))});
  const double z = p[2], u = std::min(std::max(double(p[0]) / z, double(cam.u_lo)), double(cam.u_hi));
  const double v = std::min(std::max(double(p[1]) / z, double(cam.v_lo)), double(cam.v_hi));
  const double eps = std::max(s.eps2d, 0.0);
  const double fx = cam.fx, fy = cam.fy;
  const double mx = fx * p[0] / z + double(cam.cx), my = fy * p[1] / z + double(cam.cy);
  const double rx = 1.01 * kMaxExtend * std::sqrt((fx / z) * (fx / z) * (1 + u * u) * smax * smax + eps) + 2 + 1e-5 * std::abs(mx);
  const double ry = 1.01 * kMaxExtend * std::sqrt((fy / z) * (fy / z) * (1 + v * v) * smax * smax + eps) + 2 + 1e-5 * std::abs(my);
  return mx + rx <= 0 || mx - rx >= double(s.width) || my + ry <= 0 || my - ry >= double(s.height);
}

template <typename T>
Footprint<T> project(const Camera<T>& cam, const T* mean, const Mat3<T>& cov, T opacity, const Settings& s) {
  Footprint<T> f;
  to_camera(cam, mean, f.p);
  f.cov_c = mul_nt(mul(cam.W, cov), cam.W);
  const bool in_range = in_depth_range(f.p[2], s);
  // Culled Gaussians still run through the arithmetic (their compensated opacity is an
  // output), so a stand-in depth keeps it finite.
  f.z = in_range ? f.p[2] : T(1);
  const T ru = f.p[0] / f.z, rv = f.p[1] / f.z;
  f.u = std::min(std::max(ru, cam.u_lo), cam.u_hi);
  f.v = std::min(std::max(rv, cam.v_lo), cam.v_hi);
  f.u_free = ru > cam.u_lo && ru < cam.u_hi;
  f.v_free = rv > cam.v_lo && rv < cam.v_hi;
  f.J00 = cam.fx / f.z, f.J02 = -cam.fx * f.u / f.z;
  f.J11 = cam.fy / f.z, f.J12 = -cam.fy * f.v / f.z;

  const Mat3<T>& S = f.cov_c;
  // Rows of J S, then (J S) J^T; J has zeros at (0, 1) and (1, 0).
  T* r0 = f.JS[0];
  T* r1 = f.JS[1];
  for (int k = 0; k < 3; ++k) {
    r0[k] = f.J00 * S(0, k) + f.J02 * S(2, k);
    r1[k] = f.J11 * S(1, k) + f.J12 * S(2, k);
  }
  f.a0 = r0[0] * f.J00 + r0[2] * f.J02;
  f.c0 = r1[1] * f.J11 + r1[2] * f.J12;
  f.b = T(0.5) * ((r0[1] * f.J11 + r0[2] * f.J12) + (r1[0] * f.J00 + r1[2] * f.J02));
  f.mean2d[0] = cam.fx * f.p[0] / f.z + cam.cx;
  f.mean2d[1] = cam.fy * f.p[1] / f.z + cam.cy;

  f.det_orig = f.a0 * f.c0 - f.b * f.b;
  f.a = f.a0 + T(s.eps2d), f.c = f.c0 + T(s.eps2d);
  f.det = f.a * f.c - f.b * f.b;
  f.valid = in_range && f.det > T(0);
  const T det_safe = f.valid ? f.det : T(1);
  f.conic[0] = f.c / det_safe, f.conic[1] = -f.b / det_safe, f.conic[2] = f.a / det_safe;
  f.comp = s.antialiased ? std::sqrt(std::max(f.det_orig / det_safe, T(0))) : T(1);
  f.opacity = s.antialiased ? opacity * f.comp : opacity;
  f.valid = f.valid && f.opacity >= T(kAlphaMin);

  // Opacity-aware extent: beyond sqrt(2 ln(opacity / alpha_min)) sigma alpha < 1/255.
  const T ratio = f.valid ? f.opacity / T(kAlphaMin) : T(1);
  const T extend = std::min(std::sqrt(T(2) * std::log(std::max(ratio, T(1)))), T(kMaxExtend));
  const T var[2] = {f.a, f.c};
  for (int k = 0; k < 2; ++k)
    f.radius[k] = f.valid ? std::min(std::ceil(extend * std::sqrt(std::max(var[k], T(0)))), T(kMaxRadiusPx)) : T(0);
  f.valid = f.valid && f.mean2d[0] + f.radius[0] > T(0) && f.mean2d[0] - f.radius[0] < T(s.width) &&
            f.mean2d[1] + f.radius[1] > T(0) && f.mean2d[1] - f.radius[1] < T(s.height) &&
            (f.radius[0] > T(0) || f.radius[1] > T(0));
  return f;
}

}  // namespace lhgs::proj
