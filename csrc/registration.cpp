// The one place where the dispatcher schemas of every op are declared.
// CPU kernels: TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) in csrc/<op>/<op>.cpp.
// Autograd and fake (meta) kernels: edgestereo_ops/_registrations.py.
// A backward op returns an empty tensor (shape [0]) for a gradient it was not asked for.
#include <Python.h>

#include <torch/library.h>

#include "isa.h"
#include "output_cache.h"

TORCH_LIBRARY(edgestereo_ops, m) {
  // out: [B, G, D, H, W]; out[b, g, i, y, x] = mean_{c in g} left[b,c,y,x] * right[b,c,y,x-d_i].
  m.def("correlation1d(Tensor left, Tensor right, int max_disp, int min_disp, int stride, "
        "int groups) -> Tensor");
  m.def("correlation1d_backward(Tensor grad_output, Tensor left, Tensor right, int max_disp, "
        "int min_disp, int stride, int groups, bool need_left, bool need_right) "
        "-> (Tensor, Tensor)");
  // (out [B, C, H, W], mask [B, 1, H, W] or empty when return_mask is false).
  m.def("disparity_warp(Tensor features, Tensor disparity, str padding_mode, bool return_mask) "
        "-> (Tensor, Tensor)");
  m.def("disparity_warp_backward(Tensor grad_output, Tensor features, Tensor disparity, "
        "str padding_mode, bool need_features, bool need_disparity) -> (Tensor, Tensor)");
  // A 0-D loss for reduction 'mean'/'sum', [B, 1, H, W] for 'none'.
  m.def("edge_aware_smoothness(Tensor disparity, Tensor edge, float beta, Tensor? mask, "
        "str reduction) -> Tensor");
  m.def("edge_aware_smoothness_backward(Tensor grad_output, Tensor disparity, Tensor edge, "
        "float beta, Tensor? mask, str reduction, bool need_disparity, bool need_edge) "
        "-> (Tensor, Tensor)");

  m.def("cpu_capability() -> str",
        []() -> std::string { return edgestereo::isa_name(edgestereo::active_isa()); });
  m.def("best_cpu_capability() -> str",
        []() -> std::string { return edgestereo::isa_name(edgestereo::best_supported_isa()); });
  m.def("set_cpu_capability(str isa) -> str",
        [](std::string isa) { return edgestereo::set_active_isa(isa); });

  // The cache of large output buffers (csrc/output_cache.h).
  m.def("output_cache_info() -> int[]", []() -> std::vector<int64_t> {
    const auto s = edgestereo::output_cache_stats();
    return {s.cached_bytes, s.cached_buffers, s.limit_bytes, s.hits, s.misses};
  });
  m.def("empty_output_cache() -> ()", []() { edgestereo::empty_output_cache(); });
  m.def("set_output_cache_limit(int bytes) -> int",
        [](int64_t bytes) { return edgestereo::set_output_cache_limit(bytes); });
}

// Importing edgestereo_ops._C only has to load this library (which runs the
// registrations above); the module itself is empty.
extern "C" PyObject* PyInit__C(void) {
  static struct PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "_C", nullptr, -1, nullptr};
  return PyModule_Create(&module_def);
}
