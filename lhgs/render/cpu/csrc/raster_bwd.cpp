// Backward pass: per tile, replays the Gaussians back to front and recovers each pixel's
// transmittance by division (T_i = T_{i+1} / (1 - alpha_i)), as gsplat's kernel does.
// Each (tile, Gaussian) pair writes its gradient sum into its own row of a per-isect
// buffer, which a final pass reduces per Gaussian in a fixed order: the result does not
// depend on the thread count or on the schedule.
#include "raster_bwd.h"
#include "threads.h"

#include <omp.h>

namespace lhgs {
namespace {

// Column layout of one row of the per-isect gradient buffer.
enum Column : int64_t { kMeanX, kMeanY, kConicA, kConicB, kConicC, kOpacity, kColor0 };

struct BackwardScratch {
  std::vector<float> T;        // [P] transmittance in front of the Gaussian being replayed
  std::vector<float> behind;   // [D, P] features composited behind it ("buffer" in gsplat)
  std::vector<float> v_color;  // [D, P] dL/d render_colors
  std::vector<float> v_alpha_final;  // [P] T_final (dL/d alpha_out - background . dL/d colour)
  std::vector<int32_t> last;   // [P] last contributing isect, -1 if none
  std::vector<simd::f32x8> v_rgb;  // [D] lane sums of dL/dcolour of the Gaussian being replayed
  TileGaussians gauss;

  explicit BackwardScratch(const RasterInputs& in) {
    const int64_t P = in.tile_size * in.tile_size;
    for (auto* v : {&T, &v_alpha_final}) v->resize(P);
    for (auto* v : {&behind, &v_color}) v->resize(P * in.n_channels);
    last.resize(P);
    v_rgb.resize(in.n_channels);
  }
};

// Loads the per-pixel gradients and forward state of a tile; returns its largest last id.
int32_t load_tile(const RasterInputs& in, const TileFrame& tile, const BackwardInputs& bw, BackwardScratch& s) {
  const int64_t ts = in.tile_size, D = in.n_channels, P = ts * ts;
  std::fill(s.behind.begin(), s.behind.end(), 0.f);
  std::fill(s.v_color.begin(), s.v_color.end(), 0.f);
  std::fill(s.v_alpha_final.begin(), s.v_alpha_final.end(), 0.f);
  std::fill(s.T.begin(), s.T.end(), 1.f);
  std::fill(s.last.begin(), s.last.end(), -1);
  const float* bg = in.backgrounds ? in.backgrounds + tile.camera * D : nullptr;
  int32_t tile_last = -1;
  for (int64_t y = 0; y < tile.rows; ++y)
    for (int64_t x = 0; x < tile.cols; ++x) {
      const int64_t p = y * ts + x, pix = tile.pixel_index(in, x, y);
      float bg_dot = 0.f;
      for (int64_t k = 0; k < D; ++k) {
        const float v = bw.v_colors[pix * D + k];
        s.v_color[k * P + p] = v;
        if (bg) bg_dot += bg[k] * v;
      }
      s.T[p] = bw.transmittance[pix];
      s.v_alpha_final[p] = s.T[p] * (bw.v_alphas[pix] - bg_dot);
      s.last[p] = bw.last_ids[pix];
      tile_last = std::max(tile_last, s.last[p]);
    }
  return tile_last;
}

// Per-lane gradient sums of one Gaussian over the pixels of a tile, reduced across the
// lanes once the Gaussian is done.
struct GaussGrad {
  simd::f32x8 mean_x{}, mean_y{}, a{}, b{}, c{}, opacity{}, abs_x{}, abs_y{};
};

// Replays one Gaussian over one row span, a block of kLanes pixels at a time; adds its
// pixel gradients to `grad` and to the per-channel lane sums `v_rgb` [D].
inline void replay_row(BackwardScratch& s, const TileGaussians& g, int64_t j, int32_t isect, int64_t row,
                       int64_t ts, int64_t D, GaussGrad& grad, simd::f32x8* v_rgb) {
  using namespace simd;
  const float a = g.ca[j], b = g.cb[j], c = g.cc[j], o = g.op[j];
  const int64_t P = ts * ts;
  const float dy = g.my[j] - (static_cast<float>(row) + 0.5f);
  const float* col = g.color.data() + j * D;
  for (int32_t x0 = g.x_lo[j]; x0 < g.x_hi[j]; x0 += kLanes) {
    const int64_t base = row * ts + x0;
    const f32x8 dx = g.mx[j] - (iota() + (static_cast<float>(x0) + 0.5f));
    const f32x8 sigma = 0.5f * (a * dx * dx + c * dy * dy) + b * dx * dy;
    const f32x8 vis = exp_nonpositive(-sigma);
    const f32x8 alpha = min_of(kAlphaMax, o * vis);
    const i32x8 valid = (isect <= load(&s.last[base])) & (sigma >= 0.f) & (alpha >= kAlphaMin);
    const f32x8 zero = splat(0.f);
    const f32x8 ra = 1.f / (1.f - alpha);
    const f32x8 T_old = load(&s.T[base]);
    const f32x8 T = select(valid, T_old * ra, zero);  // transmittance in front of this Gaussian
    store(&s.T[base], select(valid, T, T_old));
    const f32x8 w = alpha * T;                          // its weight (0 on invalid lanes)
    const f32x8 rk = select(valid, ra, zero);
    f32x8 v_alpha = select(valid, ra * load(&s.v_alpha_final[base]), zero);
    for (int64_t k = 0; k < D; ++k) {
      const f32x8 vc = load(&s.v_color[k * P + base]);
      float* behind = &s.behind[k * P + base];
      const f32x8 behind_k = load(behind);
      v_rgb[k] += w * vc;
      v_alpha += (col[k] * T - behind_k * rk) * vc;
      store(behind, behind_k + col[k] * w);
    }
    // A clamped alpha (0.999) does not depend on sigma or opacity.
    const i32x8 unclamped = valid & (o * vis <= kAlphaMax);
    const f32x8 v_sigma = select(unclamped, -o * vis * v_alpha, zero);
    grad.a += 0.5f * v_sigma * dx * dx;
    grad.b += v_sigma * dx * dy;
    grad.c += 0.5f * v_sigma * dy * dy;
    const f32x8 lx = v_sigma * (a * dx + b * dy), ly = v_sigma * (b * dx + c * dy);
    grad.mean_x += lx;
    grad.mean_y += ly;
    grad.abs_x += abs(lx);
    grad.abs_y += abs(ly);
    grad.opacity += select(unclamped, vis * v_alpha, zero);
  }
}

void replay_tile(const RasterInputs& in, const BackwardInputs& bw, int64_t slot, BackwardScratch& s,
                 float* isect_grads, int64_t K, bool absgrad) {
  const TileFrame tile(in, slot);
  const int64_t ts = in.tile_size, D = in.n_channels;
  const int64_t begin = in.slot_begin(slot);
  const int32_t tile_last = load_tile(in, tile, bw, s);
  if (tile_last < begin) return;
  s.gauss.gather(in, tile, begin, tile_last + 1);
  for (int64_t j = s.gauss.n - 1; j >= 0; --j) {
    GaussGrad grad;
    std::fill(s.v_rgb.begin(), s.v_rgb.end(), simd::f32x8{});
    for (int64_t row = s.gauss.y_lo[j]; row < s.gauss.y_hi[j]; ++row)
      replay_row(s, s.gauss, j, static_cast<int32_t>(begin + j), row, ts, D, grad, s.v_rgb.data());
    float* out = isect_grads + (begin + j) * K;
    out[kMeanX] = simd::sum(grad.mean_x), out[kMeanY] = simd::sum(grad.mean_y);
    out[kConicA] = simd::sum(grad.a), out[kConicB] = simd::sum(grad.b), out[kConicC] = simd::sum(grad.c);
    out[kOpacity] = simd::sum(grad.opacity);
    for (int64_t k = 0; k < D; ++k) out[kColor0 + k] = simd::sum(s.v_rgb[k]);
    if (absgrad) out[kColor0 + D] = simd::sum(grad.abs_x), out[kColor0 + D + 1] = simd::sum(grad.abs_y);
  }
}

// Sums the per-isect rows [M, K] into per-Gaussian rows [G, K]. Each thread owns a
// contiguous range of Gaussians and scans all isects in order, so every sum is taken in
// isect order whatever the thread count.
void reduce_by_gaussian(const float* isect_grads, const int32_t* flatten_ids, int64_t M, int64_t K,
                        float* out, int64_t G) {
#pragma omp parallel num_threads(kernel_threads())
  {
    const int64_t n_threads = omp_get_num_threads(), t = omp_get_thread_num();
    const int64_t g_lo = G * t / n_threads, g_hi = G * (t + 1) / n_threads;
    for (int64_t i = 0; i < M; ++i) {
      const int64_t g = flatten_ids[i];
      if (g < g_lo || g >= g_hi) continue;
      for (int64_t k = 0; k < K; ++k) out[g * K + k] += isect_grads[i * K + k];
    }
  }
}

}  // namespace

std::vector<torch::Tensor> rasterize_bwd(const torch::Tensor& means2d, const torch::Tensor& conics,
                                         const torch::Tensor& colors, const torch::Tensor& opacities,
                                         const c10::optional<torch::Tensor>& backgrounds, int64_t width,
                                         int64_t height, int64_t tile_size, const torch::Tensor& offsets,
                                         const torch::Tensor& flatten_ids, const torch::Tensor& transmittance,
                                         const torch::Tensor& last_ids, const torch::Tensor& v_render_colors,
                                         const torch::Tensor& v_render_alphas, bool absgrad) {
  const RasterInputs in = make_inputs(means2d, conics, colors, opacities, backgrounds, width, height,
                                      tile_size, offsets, flatten_ids);
  for (const auto* t : {&transmittance, &v_render_colors, &v_render_alphas})
    TORCH_CHECK(t->scalar_type() == torch::kFloat32 && t->is_contiguous(),
                "rasterize_cpu backward: image tensors must be contiguous float32");
  TORCH_CHECK(last_ids.scalar_type() == torch::kInt32 && last_ids.is_contiguous(),
              "rasterize_cpu backward: last_ids must be contiguous int32");
  const BackwardInputs bw{transmittance.data_ptr<float>(), last_ids.data_ptr<int32_t>(),
                          v_render_colors.data_ptr<float>(), v_render_alphas.data_ptr<float>()};
  const int64_t D = in.n_channels, K = kColor0 + D + (absgrad ? 2 : 0);
  const int64_t G = means2d.numel() / 2;
  auto isect_grads = torch::zeros({in.n_isects, K}, means2d.options());
#pragma omp parallel num_threads(kernel_threads())
  {
    BackwardScratch scratch(in);
#pragma omp for schedule(dynamic, 1)
    for (int64_t slot = 0; slot < in.n_slots(); ++slot)
      replay_tile(in, bw, slot, scratch, isect_grads.data_ptr<float>(), K, absgrad);
  }
  auto per_gauss = torch::zeros({G, K}, means2d.options());
  reduce_by_gaussian(isect_grads.data_ptr<float>(), in.flatten_ids, in.n_isects, K, per_gauss.data_ptr<float>(), G);

  const auto sizes = means2d.sizes();  // [C, N, 2]
  auto part = [&](int64_t from, int64_t width_k, int64_t last_dim) {
    return per_gauss.narrow(1, from, width_k).reshape({sizes[0], sizes[1], last_dim});
  };
  auto v_opacity = per_gauss.select(1, kOpacity).reshape({sizes[0], sizes[1]});
  auto v_abs = absgrad ? part(kColor0 + D, 2, 2) : torch::Tensor();
  return {part(kMeanX, 2, 2), part(kConicA, 3, 3), part(kColor0, D, D), v_opacity,
          absgrad ? v_abs : torch::empty({0}, means2d.options())};
}

}  // namespace lhgs
