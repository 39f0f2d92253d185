// Python bindings of the CPU renderer kernels; the autograd wrappers are
// lhgs/render/cpu/raster.py (raster), projection.py (projection) and tiles.py (binning).
#include "isect.h"
#include "projection.h"
#include "raster_bwd.h"
#include "raster_fwd.h"
#include "threads.h"

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("rasterize_fwd", &lhgs::rasterize_fwd, "Tile rasterizer forward (float32, CPU)");
  m.def("rasterize_bwd", &lhgs::rasterize_bwd, "Tile rasterizer backward (float32, CPU)");
  m.def("project_fwd", &lhgs::project_fwd, "Pinhole EWA projection forward (float32/float64, CPU)");
  m.def("project_bwd", &lhgs::project_bwd, "Pinhole EWA projection backward (float32/float64, CPU)");
  m.def("set_kernel_threads", &lhgs::set_kernel_threads, "Team size of the kernels' parallel regions (0: OpenMP's default)");
  m.def("kernel_threads", &lhgs::kernel_threads, "Team size the kernels' parallel regions use now");
  m.def("isect_tiles_cpu", &lhgs::isect_tiles_cpu, "Tile binning sorted by camera, tile, depth (CPU)");
}
