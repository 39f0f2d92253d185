// Eight-lane float vectors (GCC/Clang vector extensions) for the raster row loops.
//
// The compilers do not auto-vectorise the per-pixel compositing step (its selects on float
// comparisons count as control flow under -ftrapping-math), so the lanes are explicit.
// Vector extensions rather than intrinsics keep the code portable: on x86 with
// -march=native they become AVX/AVX-512VL instructions, elsewhere whatever the target has.
#pragma once

#include <cstdint>
#include <cstring>

namespace lhgs::simd {

constexpr int32_t kLanes = 8;

typedef float f32x8 __attribute__((vector_size(32)));
typedef int32_t i32x8 __attribute__((vector_size(32)));  // also the type of comparison masks

inline f32x8 load(const float* p) {
  f32x8 v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
inline i32x8 load(const int32_t* p) {
  i32x8 v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
inline void store(float* p, f32x8 v) { std::memcpy(p, &v, sizeof(v)); }
inline void store(int32_t* p, i32x8 v) { std::memcpy(p, &v, sizeof(v)); }

inline f32x8 splat(float x) { return f32x8{} + x; }
inline i32x8 splat(int32_t x) { return i32x8{} + x; }

// Lane offsets 0..7, as floats.
inline f32x8 iota() { return f32x8{0.f, 1.f, 2.f, 3.f, 4.f, 5.f, 6.f, 7.f}; }

inline f32x8 select(i32x8 mask, f32x8 yes, f32x8 no) { return mask ? yes : no; }
inline i32x8 select(i32x8 mask, i32x8 yes, i32x8 no) { return mask ? yes : no; }

// std::min(bound, x) per lane: `bound` unless x < bound.
inline f32x8 min_of(float bound, f32x8 x) { return select(x < bound, x, splat(bound)); }

inline f32x8 abs(f32x8 x) { return reinterpret_cast<f32x8>(reinterpret_cast<i32x8>(x) & 0x7fffffff); }

inline float sum(f32x8 v) {
  return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
}
inline int32_t sum(i32x8 v) {
  return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
}

// exp(x) for x <= 0 (clamped to [-87, 0]): Cody-Waite reduction x = k ln2 + r, a degree-7
// Taylor polynomial for exp(r), |r| <= ln2 / 2, and 2^k from the exponent bits. Relative
// error below 2e-7 (about 1 ulp), which is within the twin's float32 tolerance.
inline f32x8 exp_nonpositive(f32x8 x) {
  x = select(x > 0.f, splat(0.f), select(x < -87.f, splat(-87.f), x));
  const f32x8 t = x * 1.44269504f + 0.5f;
  i32x8 k = __builtin_convertvector(t, i32x8);  // truncates toward zero
  k += __builtin_convertvector(k, f32x8) > t;  // mask is -1 where truncation rounded up: floor
  const f32x8 kf = __builtin_convertvector(k, f32x8);
  const f32x8 r = (x - kf * 0.693359375f) + kf * 2.12194440e-4f;  // ln 2 split, high part exact
  f32x8 p = splat(1.f / 5040.f);
  p = p * r + 1.f / 720.f;
  p = p * r + 1.f / 120.f;
  p = p * r + 1.f / 24.f;
  p = p * r + 1.f / 6.f;
  p = p * r + 0.5f;
  p = p * r + 1.f;
  p = p * r + 1.f;
  return p * reinterpret_cast<f32x8>((k + 127) << 23);  // 2^k, k in [-126, 0]
}

}  // namespace lhgs::simd
