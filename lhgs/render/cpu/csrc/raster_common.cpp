#include "raster_common.h"

namespace lhgs {

RasterInputs make_inputs(const torch::Tensor& means2d, const torch::Tensor& conics,
                         const torch::Tensor& colors, const torch::Tensor& opacities,
                         const c10::optional<torch::Tensor>& backgrounds, int64_t width,
                         int64_t height, int64_t tile_size, const torch::Tensor& offsets,
                         const torch::Tensor& flatten_ids) {
  // The Python wrapper validates shapes and dtypes with user-facing messages; these
  // checks only guard the raw pointer arithmetic below.
  for (const auto* t : {&means2d, &conics, &colors, &opacities}) {
    TORCH_CHECK(t->scalar_type() == torch::kFloat32 && t->is_contiguous(),
                "rasterize_cpu: Gaussian tensors must be contiguous float32");
  }
  TORCH_CHECK(offsets.scalar_type() == torch::kInt32 && offsets.is_contiguous() && offsets.dim() == 3,
              "rasterize_cpu: isect_offsets must be contiguous int32 [C, TH, TW]");
  TORCH_CHECK(flatten_ids.scalar_type() == torch::kInt32 && flatten_ids.is_contiguous(),
              "rasterize_cpu: flatten_ids must be contiguous int32");
  TORCH_CHECK(tile_size > 0 && tile_size % kLanes == 0, "rasterize_cpu: tile_size must be a multiple of ", kLanes);
  RasterInputs in{};
  in.means2d = means2d.data_ptr<float>();
  in.conics = conics.data_ptr<float>();
  in.colors = colors.data_ptr<float>();
  in.opacities = opacities.data_ptr<float>();
  in.backgrounds = nullptr;
  if (backgrounds.has_value()) {
    TORCH_CHECK(backgrounds->scalar_type() == torch::kFloat32 && backgrounds->is_contiguous(),
                "rasterize_cpu: backgrounds must be contiguous float32");
    in.backgrounds = backgrounds->data_ptr<float>();
  }
  in.offsets = offsets.data_ptr<int32_t>();
  in.flatten_ids = flatten_ids.data_ptr<int32_t>();
  in.n_isects = flatten_ids.numel();
  in.n_cameras = offsets.size(0);
  in.n_channels = colors.size(-1);
  in.width = width;
  in.height = height;
  in.tile_size = tile_size;
  in.tile_height = offsets.size(1);
  in.tile_width = offsets.size(2);
  return in;
}

namespace {

// Tile-local pixel interval [lo, hi) whose centres (i + 0.5) lie within `reach` of `centre`,
// widened by one pixel against rounding and clipped to [0, size).
void reach_interval(double centre, double reach, int64_t size, int32_t* lo, int32_t* hi) {
  const double first = std::floor(centre - 0.5 - reach) - 1.0;
  const double last = std::floor(centre - 0.5 + reach) + 2.0;
  *lo = static_cast<int32_t>(std::clamp(first, 0.0, static_cast<double>(size)));
  *hi = static_cast<int32_t>(std::clamp(last, 0.0, static_cast<double>(size)));
}

// Widens [lo, hi) to whole SIMD blocks of kLanes pixels (at most up to the tile size):
// short spans then run as one masked-free vector instead of a scalar remainder loop.
// The extra lanes are evaluated exactly like the others, so results do not change.
void align_to_lanes(int64_t tile_size, int32_t* lo, int32_t* hi) {
  if (*lo >= *hi) return;
  *lo = *lo / kLanes * kLanes;
  *hi = static_cast<int32_t>(std::min<int64_t>(tile_size, (*hi + kLanes - 1) / kLanes * kLanes));
}

}  // namespace

void TileGaussians::gather(const RasterInputs& in, const TileFrame& tile, int64_t begin, int64_t end) {
  n = end - begin;
  const int64_t D = in.n_channels;
  for (auto* v : {&mx, &my, &ca, &cb, &cc, &op}) v->resize(n);
  for (auto* v : {&x_lo, &x_hi, &y_lo, &y_hi}) v->resize(n);
  color.resize(n * D);
  for (int64_t j = 0; j < n; ++j) {
    const int64_t g = in.flatten_ids[begin + j];
    const float x = in.means2d[2 * g] - static_cast<float>(tile.x0);
    const float y = in.means2d[2 * g + 1] - static_cast<float>(tile.y0);
    const float a = in.conics[3 * g], b = in.conics[3 * g + 1], c = in.conics[3 * g + 2];
    const float o = in.opacities[g];
    mx[j] = x, my[j] = y, ca[j] = a, cb[j] = b, cc[j] = c, op[j] = o;
    std::memcpy(&color[j * D], in.colors + g * D, sizeof(float) * D);

    // alpha >= 1/255 needs sigma <= ln(255 opacity); the ellipse of that level bounds
    // the pixels to visit. Ill-conditioned or indefinite conics (where float sigma has
    // large cancellation error, or sigma < 0 regions exist) fall back to the whole tile.
    if (!(o >= kAlphaMin)) {
      x_lo[j] = x_hi[j] = y_lo[j] = y_hi[j] = 0;
      continue;
    }
    const double level = std::log(static_cast<double>(o) / kAlphaMin);
    const double det = static_cast<double>(a) * c - static_cast<double>(b) * b;
    const bool well_posed = a > 0.f && c > 0.f && det > 1e-4 * static_cast<double>(a) * c &&
                            std::isfinite(det) && std::isfinite(x) && std::isfinite(y);
    if (!well_posed) {
      x_lo[j] = y_lo[j] = 0;
      x_hi[j] = static_cast<int32_t>(tile.cols);
      y_hi[j] = static_cast<int32_t>(tile.rows);
      align_to_lanes(in.tile_size, &x_lo[j], &x_hi[j]);
      continue;
    }
    // Slack on the level covers float rounding of sigma and alpha (see decisions doc).
    const double padded = level * 1.01 + 0.05;
    reach_interval(x, std::sqrt(2.0 * padded * c / det), tile.cols, &x_lo[j], &x_hi[j]);
    reach_interval(y, std::sqrt(2.0 * padded * a / det), tile.rows, &y_lo[j], &y_hi[j]);
    align_to_lanes(in.tile_size, &x_lo[j], &x_hi[j]);
  }
}

}  // namespace lhgs
