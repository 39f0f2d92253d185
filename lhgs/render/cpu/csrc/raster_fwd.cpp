// Forward pass: front-to-back alpha compositing per 16x16 tile, Gaussian-outer and
// pixel-inner, so that the inner loop runs over a row of pixels in SIMD lanes.
#include "raster_fwd.h"
#include "threads.h"

namespace lhgs {
namespace {

// Per-thread running state of the pixels of one tile, allocated once per thread and
// reused for every tile. P = tile_size^2 pixels, row-major within the tile.
struct ForwardScratch {
  std::vector<float> T;        // [P] transmittance so far
  std::vector<float> acc;      // [D, P] accumulated features (channel-major: SIMD over pixels)
  std::vector<int32_t> done;   // [P] 1 once the pixel has stopped (or lies outside the image)
  std::vector<int32_t> last;   // [P] isect index of the last contributing Gaussian, -1 if none
  std::vector<int32_t> stop;   // [P] isect index at which the pixel stopped, -1 if it did not
  TileGaussians gauss;

  explicit ForwardScratch(const RasterInputs& in) {
    const int64_t P = in.tile_size * in.tile_size;
    T.resize(P);
    acc.resize(P * in.n_channels);
    done.resize(P);
    last.resize(P);
    stop.resize(P);
  }
};

// Composites one Gaussian over one row span, a block of kLanes pixels at a time; returns
// how many pixels stopped on it.
inline int32_t composite_row(ForwardScratch& s, const TileGaussians& g, int64_t j, int32_t isect,
                             int64_t row, int64_t ts, int64_t D) {
  using namespace simd;
  const float a = g.ca[j], b = g.cb[j], c = g.cc[j], o = g.op[j];
  const float dy = g.my[j] - (static_cast<float>(row) + 0.5f);
  const float* col = g.color.data() + j * D;
  i32x8 stopped = splat(0);
  for (int32_t x0 = g.x_lo[j]; x0 < g.x_hi[j]; x0 += kLanes) {
    const int64_t base = row * ts + x0;
    const f32x8 dx = g.mx[j] - (iota() + (static_cast<float>(x0) + 0.5f));
    const f32x8 sigma = 0.5f * (a * dx * dx + c * dy * dy) + b * dx * dy;
    const f32x8 alpha = min_of(kAlphaMax, o * exp_nonpositive(-sigma));
    const i32x8 done = load(&s.done[base]);
    const i32x8 valid = (done == 0) & (sigma >= 0.f) & (alpha >= kAlphaMin);
    const f32x8 T = load(&s.T[base]);
    const f32x8 next_T = T * (1.f - alpha);
    const i32x8 ends = valid & (next_T <= kTransmittanceMin);
    const i32x8 adds = valid & ~ends;
    const f32x8 w = select(adds, alpha * T, splat(0.f));
    store(&s.T[base], select(adds, next_T, T));
    store(&s.last[base], select(adds, splat(isect), load(&s.last[base])));
    store(&s.stop[base], select(ends, splat(isect), load(&s.stop[base])));
    store(&s.done[base], done | (ends & 1));
    stopped -= ends;  // masks are -1 where true
    for (int64_t k = 0; k < D; ++k) {
      float* acc = &s.acc[k * ts * ts + base];
      store(acc, load(acc) + w * col[k]);
    }
  }
  return sum(stopped);
}

// Number of (Gaussian, pixel) pairs a per-pixel front-to-back loop evaluates in this tile.
int64_t reference_evaluations(const ForwardScratch& s, const TileFrame& tile, int64_t ts,
                              int64_t begin, int64_t end) {
  int64_t total = 0;
  for (int64_t y = 0; y < tile.rows; ++y)
    for (int64_t x = 0; x < tile.cols; ++x) {
      const int32_t at = s.stop[y * ts + x];
      total += at < 0 ? end - begin : at - begin + 1;
    }
  return total;
}

void render_tile(const RasterInputs& in, int64_t slot, ForwardScratch& s, const ForwardOutputs& out) {
  const TileFrame tile(in, slot);
  const int64_t ts = in.tile_size, D = in.n_channels, P = ts * ts;
  const int64_t begin = in.slot_begin(slot), end = in.slot_end(slot);
  std::fill(s.T.begin(), s.T.end(), 1.f);
  std::fill(s.acc.begin(), s.acc.end(), 0.f);
  std::fill(s.last.begin(), s.last.end(), -1);
  std::fill(s.stop.begin(), s.stop.end(), -1);
  for (int64_t p = 0; p < P; ++p) s.done[p] = (p % ts < tile.cols && p / ts < tile.rows) ? 0 : 1;

  s.gauss.gather(in, tile, begin, end);
  int64_t running = tile.cols * tile.rows;
  for (int64_t j = 0; j < s.gauss.n && running > 0; ++j) {
    const int32_t isect = static_cast<int32_t>(begin + j);
    for (int64_t row = s.gauss.y_lo[j]; row < s.gauss.y_hi[j]; ++row)
      running -= composite_row(s, s.gauss, j, isect, row, ts, D);
  }

  const float* bg = in.backgrounds ? in.backgrounds + tile.camera * D : nullptr;
  for (int64_t y = 0; y < tile.rows; ++y)
    for (int64_t x = 0; x < tile.cols; ++x) {
      const int64_t p = y * ts + x, pix = tile.pixel_index(in, x, y);
      const float T = s.T[p];
      for (int64_t k = 0; k < D; ++k)
        out.colors[pix * D + k] = s.acc[k * P + p] + (bg ? T * bg[k] : 0.f);
      out.alphas[pix] = 1.f - T;
      out.transmittance[pix] = T;
      out.last_ids[pix] = s.last[p];
    }
  if (out.evaluations) out.evaluations[slot] = reference_evaluations(s, tile, ts, begin, end);
}

}  // namespace

std::vector<torch::Tensor> rasterize_fwd(const torch::Tensor& means2d, const torch::Tensor& conics,
                                         const torch::Tensor& colors, const torch::Tensor& opacities,
                                         const c10::optional<torch::Tensor>& backgrounds,
                                         int64_t width, int64_t height, int64_t tile_size,
                                         const torch::Tensor& offsets, const torch::Tensor& flatten_ids,
                                         bool count_evaluations) {
  const RasterInputs in = make_inputs(means2d, conics, colors, opacities, backgrounds, width, height,
                                      tile_size, offsets, flatten_ids);
  const auto f32 = means2d.options();
  auto colors_out = torch::empty({in.n_cameras, height, width, in.n_channels}, f32);
  auto alphas_out = torch::empty({in.n_cameras, height, width, 1}, f32);
  auto T_out = torch::empty({in.n_cameras, height, width}, f32);
  auto last_out = torch::empty({in.n_cameras, height, width}, f32.dtype(torch::kInt32));
  auto evals = torch::zeros({count_evaluations ? in.n_slots() : 0}, f32.dtype(torch::kInt64));
  const ForwardOutputs out{colors_out.data_ptr<float>(), alphas_out.data_ptr<float>(),
                           T_out.data_ptr<float>(), last_out.data_ptr<int32_t>(),
                           count_evaluations ? evals.data_ptr<int64_t>() : nullptr};
#pragma omp parallel num_threads(kernel_threads())
  {
    ForwardScratch scratch(in);
    // Tiles differ a lot in depth complexity: dynamic scheduling balances the threads.
#pragma omp for schedule(dynamic, 1)
    for (int64_t slot = 0; slot < in.n_slots(); ++slot) render_tile(in, slot, scratch, out);
  }
  auto per_camera = count_evaluations ? evals.view({in.n_cameras, -1}).sum(1) : evals;
  return {colors_out, alphas_out, T_out, last_out, per_camera};
}

}  // namespace lhgs
