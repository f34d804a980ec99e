// The one place where the dispatcher schemas of every op are declared, on torch's
// stable ABI (STABLE_TORCH_LIBRARY): the library loads into any torch >= its
// TORCH_TARGET_VERSION (setup.py). CPU kernels: STABLE_TORCH_LIBRARY_IMPL(edgestereo_ops,
// CPU, m) in csrc/<op>/<op>.cpp. Autograd and fake (meta) kernels: each op's Python
// module, edgestereo_ops/<op>.py (correlation.py, warp.py, smoothness.py; the ops are
// listed once in edgestereo_ops/registry.py).
// A backward op returns an empty tensor (shape [0]) for a gradient it was not asked for.
#include "python_api.h"  // first: it sets the limited API

#include <torch/csrc/stable/library.h>

#include <string>
#include <vector>

#include "isa.h"
#include "output_cache.h"

namespace edgestereo {
namespace {

std::string cpu_capability() { return isa_name(active_isa()); }
std::string best_cpu_capability() { return isa_name(best_supported_isa()); }
std::string set_cpu_capability(std::string isa) { return set_active_isa(isa); }

std::vector<int64_t> output_cache_info() {
  const auto s = output_cache_stats();
  return {s.cached_bytes, s.cached_buffers, s.limit_bytes, s.hits, s.misses};
}
void empty_cache() { empty_output_cache(); }
int64_t set_cache_limit(int64_t bytes) { return set_output_cache_limit(bytes); }

}  // namespace
}  // namespace edgestereo

STABLE_TORCH_LIBRARY(edgestereo_ops, m) {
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

  m.def("cpu_capability() -> str");
  m.def("best_cpu_capability() -> str");
  m.def("set_cpu_capability(str isa) -> str");

  // The cache of large output buffers (csrc/output_cache.h).
  m.def("output_cache_info() -> int[]");
  m.def("empty_output_cache() -> ()");
  m.def("set_output_cache_limit(int bytes) -> int");
}

// Ops without tensor arguments dispatch to their CompositeExplicitAutograd kernel.
STABLE_TORCH_LIBRARY_IMPL(edgestereo_ops, CompositeExplicitAutograd, m) {
  using namespace edgestereo;
  m.impl("cpu_capability", TORCH_BOX(&cpu_capability));
  m.impl("best_cpu_capability", TORCH_BOX(&best_cpu_capability));
  m.impl("set_cpu_capability", TORCH_BOX(&set_cpu_capability));
  m.impl("output_cache_info", TORCH_BOX(&output_cache_info));
  m.impl("empty_output_cache", TORCH_BOX(&empty_cache));
  m.impl("set_output_cache_limit", TORCH_BOX(&set_cache_limit));
}

// Importing edgestereo_ops._C only has to load this library (which runs the
// registrations above); the module itself is empty. Only the limited C API is
// used (Py_LIMITED_API, setup.py), so one build serves every CPython >= 3.9.
PyMODINIT_FUNC PyInit__C(void) {
  static struct PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "_C", nullptr, -1, nullptr};
  return PyModule_Create(&module_def);
}
