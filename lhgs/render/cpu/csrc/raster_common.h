// Shared pieces of the CPU tile rasterizer: gsplat 1.5.3's thresholds, the per-tile
// Gaussian gather and the tile/pixel geometry.
#pragma once

#include <torch/extension.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "simd.h"

namespace lhgs {

// gsplat's constants (Common.h / the rasterize kernels).
constexpr float kAlphaMin = 1.f / 255.f;  // fainter contributions are skipped
constexpr float kAlphaMax = 0.999f;       // keeps 1 - alpha away from 0
constexpr float kTransmittanceMin = 1e-4f;  // a pixel stops before T falls to this
using simd::kLanes;  // pixels per SIMD block of the row loops

// The raw tensors of one rasterisation call, float32 and contiguous.
struct RasterInputs {
  const float* means2d;    // [C*N, 2] pixels
  const float* conics;     // [C*N, 3] (a, b, c), 1/pixels^2
  const float* colors;     // [C*N, D]
  const float* opacities;  // [C*N]
  const float* backgrounds;  // [C, D] or nullptr
  const int32_t* offsets;  // [C*TH*TW]
  const int32_t* flatten_ids;  // [M]
  int64_t n_isects, n_cameras, n_channels;
  int64_t width, height, tile_size, tile_width, tile_height;

  int64_t n_slots() const { return n_cameras * tile_width * tile_height; }
  int64_t slot_begin(int64_t slot) const { return offsets[slot]; }
  int64_t slot_end(int64_t slot) const {
    return slot + 1 < n_slots() ? offsets[slot + 1] : n_isects;
  }
};

RasterInputs make_inputs(const torch::Tensor& means2d, const torch::Tensor& conics,
                         const torch::Tensor& colors, const torch::Tensor& opacities,
                         const c10::optional<torch::Tensor>& backgrounds, int64_t width,
                         int64_t height, int64_t tile_size, const torch::Tensor& offsets,
                         const torch::Tensor& flatten_ids);

// Pixel geometry of one (camera, tile) slot.
struct TileFrame {
  int64_t camera;
  int64_t x0, y0;          // image coordinates of the tile's top-left pixel
  int64_t cols, rows;      // pixels of the tile inside the image (edge tiles are cropped)

  TileFrame(const RasterInputs& in, int64_t slot) {
    const int64_t per_camera = in.tile_width * in.tile_height;
    camera = slot / per_camera;
    const int64_t tile = slot % per_camera;
    x0 = (tile % in.tile_width) * in.tile_size;
    y0 = (tile / in.tile_width) * in.tile_size;
    cols = std::min(in.tile_size, in.width - x0);
    rows = std::min(in.tile_size, in.height - y0);
  }
  // Offset of pixel (x, y) of this tile in an image-major [C, H, W] buffer.
  int64_t pixel_index(const RasterInputs& in, int64_t x, int64_t y) const {
    return (camera * in.height + y0 + y) * in.width + x0 + x;
  }
};

// The Gaussians of one tile, gathered into contiguous structure-of-arrays buffers so
// that the per-pixel loops read them sequentially. Coordinates are tile-local: the mean
// is relative to the tile's top-left corner, so the pixel centre is (x + 0.5, y + 0.5).
// [x_lo, x_hi) x [y_lo, y_hi) is a conservative box of the tile pixels where the
// Gaussian can reach alpha >= 1/255 (x widened to whole SIMD blocks, possibly past the
// image edge, where pixels are inert); it is empty when it can reach none.
struct TileGaussians {
  std::vector<float> mx, my, ca, cb, cc, op, color;  // color is [n, D]
  std::vector<int32_t> x_lo, x_hi, y_lo, y_hi;
  int64_t n = 0;

  void gather(const RasterInputs& in, const TileFrame& tile, int64_t begin, int64_t end);
};

}  // namespace lhgs
