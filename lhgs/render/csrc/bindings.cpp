// Python bindings of the CPU rasterizer; the autograd wrapper is lhgs/render/cpu.py.
#include "raster_bwd.h"
#include "raster_fwd.h"

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("rasterize_fwd", &lhgs::rasterize_fwd, "Tile rasterizer forward (float32, CPU)");
  m.def("rasterize_bwd", &lhgs::rasterize_bwd, "Tile rasterizer backward (float32, CPU)");
}
