// CPU tile binning: the compiled twin of lhgs/render/tiles.py (isect_tiles +
// isect_offset_encode), bit for bit. The Python wrapper is lhgs/render/cpu/tiles.py.
#pragma once

#include <torch/extension.h>

#include <vector>

namespace lhgs {

// Returns (tiles_per_gauss [C,N] int32, isect_ids [M] int64 sorted, flatten_ids [M] int32,
// isect_offsets [C,TH,TW] int32) for float32 means2d [C,N,2], int32 radii [C,N,2] and
// float32 depths [C,N]; `tile_bits` is the tile-id width of the key.
std::vector<torch::Tensor> isect_tiles_cpu(const torch::Tensor& means2d, const torch::Tensor& radii,
                                           const torch::Tensor& depths, int64_t tile_size, int64_t tile_width,
                                           int64_t tile_height, int64_t tile_bits);

}  // namespace lhgs
