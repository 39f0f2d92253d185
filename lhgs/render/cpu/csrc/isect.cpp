// Tile binning as a stable counting sort by (camera, tile) followed by a sort by depth
// inside each tile: the same order as one stable sort of the 64-bit keys
// (camera | tile | depth bits) over the flattened Gaussians, without sorting all of them.
#include "isect.h"
#include "threads.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace lhgs {
namespace {

// Tile rectangle [x0, x1) x [y0, y1) of one footprint, computed in float32 as tiles.py does.
struct TileRect {
  int64_t x0, y0, x1, y1;
  int64_t count() const { return (x1 - x0) * (y1 - y0); }
};

TileRect tile_rect(const float* mean, const int32_t* radius, int64_t tile_size, int64_t tile_width,
                   int64_t tile_height) {
  const float ts = static_cast<float>(tile_size);
  const float cx = mean[0] / ts, cy = mean[1] / ts;
  const float hx = static_cast<float>(radius[0]) / ts, hy = static_cast<float>(radius[1]) / ts;
  auto bound = [](float v, int64_t limit) {
    return std::min(std::max(static_cast<int64_t>(v), int64_t{0}), limit);
  };
  return {bound(std::floor(cx - hx), tile_width), bound(std::floor(cy - hy), tile_height),
          bound(std::ceil(cx + hx), tile_width), bound(std::ceil(cy + hy), tile_height)};
}

// Depth as the low 32 bits of the key: positive float32 depths order like their bits.
uint32_t depth_bits(float depth) {
  uint32_t bits;
  std::memcpy(&bits, &depth, sizeof(bits));
  return bits;
}

}  // namespace

std::vector<torch::Tensor> isect_tiles_cpu(const torch::Tensor& means2d, const torch::Tensor& radii,
                                           const torch::Tensor& depths, int64_t tile_size, int64_t tile_width,
                                           int64_t tile_height, int64_t tile_bits) {
  TORCH_CHECK(means2d.scalar_type() == torch::kFloat32 && means2d.is_contiguous() &&
                  depths.scalar_type() == torch::kFloat32 && depths.is_contiguous() &&
                  radii.scalar_type() == torch::kInt32 && radii.is_contiguous(),
              "isect_tiles_cpu: expects contiguous float32 means2d/depths and int32 radii");
  const int64_t C = depths.size(0), N = depths.size(1), n_tiles = tile_width * tile_height;
  const float* mean = means2d.data_ptr<float>();
  const int32_t* radius = radii.data_ptr<int32_t>();
  const float* depth = depths.data_ptr<float>();

  auto tiles_per_gauss = torch::empty({C, N}, radii.options());
  int32_t* counts = tiles_per_gauss.data_ptr<int32_t>();
#pragma omp parallel for schedule(static) num_threads(kernel_threads())
  for (int64_t g = 0; g < C * N; ++g) {
    const bool alive = radius[2 * g] > 0 && radius[2 * g + 1] > 0;
    counts[g] = alive ? static_cast<int32_t>(
                            tile_rect(mean + 2 * g, radius + 2 * g, tile_size, tile_width, tile_height).count())
                      : 0;
  }

  // Per-slot counts, then exclusive prefix sums: the slot offsets.
  auto offsets = torch::zeros({C, tile_height, tile_width}, radii.options());
  int32_t* slot_begin = offsets.data_ptr<int32_t>();
  std::vector<int64_t> cursor(C * n_tiles + 1, 0);
  for (int64_t g = 0; g < C * N; ++g) {
    if (counts[g] == 0) continue;
    const TileRect r = tile_rect(mean + 2 * g, radius + 2 * g, tile_size, tile_width, tile_height);
    const int64_t base = (g / N) * n_tiles;
    for (int64_t y = r.y0; y < r.y1; ++y)
      for (int64_t x = r.x0; x < r.x1; ++x) ++cursor[base + y * tile_width + x + 1];
  }
  for (int64_t s = 0; s < C * n_tiles; ++s) cursor[s + 1] += cursor[s];
  const int64_t M = cursor[C * n_tiles];
  for (int64_t s = 0; s < C * n_tiles; ++s) slot_begin[s] = static_cast<int32_t>(cursor[s]);

  // Stable scatter in flattened Gaussian order.
  auto flatten_ids = torch::empty({M}, radii.options());
  int32_t* ids = flatten_ids.data_ptr<int32_t>();
  for (int64_t g = 0; g < C * N; ++g) {
    if (counts[g] == 0) continue;
    const TileRect r = tile_rect(mean + 2 * g, radius + 2 * g, tile_size, tile_width, tile_height);
    const int64_t base = (g / N) * n_tiles;
    for (int64_t y = r.y0; y < r.y1; ++y)
      for (int64_t x = r.x0; x < r.x1; ++x) ids[cursor[base + y * tile_width + x]++] = static_cast<int32_t>(g);
  }

  // A tile's ids are increasing after the scatter, so its stable sort by depth is a plain
  // sort of (depth bits, id) pairs packed into one 64-bit integer.
  auto isect_ids = torch::empty({M}, means2d.options().dtype(torch::kInt64));
  int64_t* keys = isect_ids.data_ptr<int64_t>();
#pragma omp parallel num_threads(kernel_threads())
  {
    std::vector<uint64_t> pairs;
#pragma omp for schedule(dynamic, 8)
    for (int64_t s = 0; s < C * n_tiles; ++s) {
      const int64_t begin = slot_begin[s], end = s + 1 < C * n_tiles ? slot_begin[s + 1] : M;
      pairs.resize(end - begin);
      for (int64_t k = begin; k < end; ++k)
        pairs[k - begin] = (uint64_t{depth_bits(depth[ids[k]])} << 32) | static_cast<uint32_t>(ids[k]);
      std::sort(pairs.begin(), pairs.end());
      const int64_t upper = ((s / n_tiles) << tile_bits) | (s % n_tiles);
      for (int64_t k = begin; k < end; ++k) {
        const uint64_t pair = pairs[k - begin];
        ids[k] = static_cast<int32_t>(pair & 0xFFFFFFFFu);
        keys[k] = (upper << 32) | static_cast<int64_t>(pair >> 32);
      }
    }
  }
  return {tiles_per_gauss, isect_ids, flatten_ids, offsets};
}

}  // namespace lhgs
