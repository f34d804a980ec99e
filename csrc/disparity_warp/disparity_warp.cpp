// CPU entry points of edgestereo_ops::disparity_warp and its backward (stable ABI):
// argument checks, contiguous inputs, output allocation, threading over rows; the
// arithmetic is in the per-ISA kernel files.
#include <torch/csrc/stable/library.h>
#include <torch/csrc/stable/ops.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <tuple>

#include "common.h"
#include "disparity_warp/kernel.h"
#include "isa.h"
#include "output_cache.h"
#include "parallel.h"

namespace edgestereo {
namespace disparity_warp {
namespace {

Shape check_args(const Tensor& features, const Tensor& disparity,
                 const std::string& padding_mode) {
  check_float_tensor(features, "features", 4, "[B, C, H, W]");
  check_float_tensor(disparity, "disparity", 4, "[B, 1, H, W]");
  check_like(features, "features", disparity, "disparity", /*same_shape=*/false);
  const int64_t B = features.size(0), C = features.size(1), H = features.size(2),
                W = features.size(3);
  ES_CHECK_VALUE(disparity.size(1) == 1,
                 "disparity: expected one channel [B, 1, H, W], got shape ", sizes_of(disparity));
  ES_CHECK_VALUE(disparity.size(0) == B && disparity.size(2) == H && disparity.size(3) == W,
                 "disparity: expected shape [", B, ", 1, ", H, ", ", W, "] to match features ",
                 sizes_of(features), ", got ", sizes_of(disparity));
  ES_CHECK_VALUE(padding_mode == "zeros" || padding_mode == "border",
                 "padding_mode: expected one of ('zeros', 'border'), got '", padding_mode, "'");
  return Shape{B, C, H, W, padding_mode == "border"};
}

// Per-worker scratch: 64-byte aligned, as the kernels expect (kernel.h).
struct FreeDeleter {
  void operator()(void* p) const { std::free(p); }
};
std::shared_ptr<void> scratch_buffer(int64_t bytes) {
  void* p = nullptr;
  if (posix_memalign(&p, 64, bytes > 0 ? size_t(bytes) : 64) != 0) throw std::bad_alloc();
  return std::shared_ptr<void>(p, FreeDeleter());
}

// Rows are the work items (csrc/parallel.h); a chunk carries ~64k elements of work,
// and there are at least ~8 chunks per thread. Each worker has its own scratch, sized
// by the table `k` whose `kernel` runs: the caller looks the table up once, so a
// concurrent set_cpu_capability() cannot size the scratch for another path.
template <class T, class Fn>
void run_rows(const Kernels& k, const Shape& s, bool backward, Fn kernel, const Pointers<T>& p) {
  const int64_t bytes = k.scratch_bytes(s, sizeof(T), backward);
  const int64_t rows = s.B * s.H, per_row = (s.C + 1) * s.W;
  const int64_t by_work = (int64_t(1) << 16) / (per_row > 0 ? per_row : 1);
  const int64_t spread = rows / (8 * num_threads());
  parallel_chunks(rows, by_work < spread ? by_work : spread, [&] {
    std::shared_ptr<void> scratch = scratch_buffer(bytes);
    return [&s, &p, kernel, scratch](int64_t begin, int64_t end) {
      kernel(s, p, scratch.get(), begin, end);
    };
  });
}

std::tuple<Tensor, Tensor> forward(Tensor features, Tensor disparity, std::string padding_mode,
                                   bool return_mask) {
  const Shape s = check_args(features, disparity, padding_mode);
  const ScalarType dtype = features.scalar_type();
  Tensor out = empty_output({s.B, s.C, s.H, s.W}, dtype);
  Tensor mask = return_mask ? empty_output({s.B, 1, s.H, s.W}, dtype) : empty_cpu({0}, dtype);
  if (s.B * s.H * s.W == 0) return {out, mask};
  const Tensor F = torch::stable::contiguous(features), D = torch::stable::contiguous(disparity);
  const Kernels& k = kernels_for(active_isa());
  with_storage(dtype, [&](auto tag) {
    using S = decltype(tag);
    Pointers<S> p{in_ptr<S>(F), in_ptr<S>(D), out_ptr<S>(out),
                  return_mask ? out_ptr<S>(mask) : nullptr, nullptr, nullptr, nullptr};
    run_rows(k, s, false, forward_of(k, tag), p);
  });
  return {out, mask};
}

std::tuple<Tensor, Tensor> backward(Tensor grad_output, Tensor features, Tensor disparity,
                                    std::string padding_mode, bool need_features,
                                    bool need_disparity) {
  const Shape s = check_args(features, disparity, padding_mode);
  check_float_tensor(grad_output, "grad_output", 4, "[B, C, H, W]");
  check_like(features, "features", grad_output, "grad_output");
  const ScalarType dtype = features.scalar_type();
  Tensor grad_features =
      need_features ? empty_output({s.B, s.C, s.H, s.W}, dtype) : empty_cpu({0}, dtype);
  Tensor grad_disparity =
      need_disparity ? empty_output({s.B, 1, s.H, s.W}, dtype) : empty_cpu({0}, dtype);
  if ((!need_features && !need_disparity) || s.B * s.H * s.W == 0) {
    return {grad_features, grad_disparity};
  }
  // features is only read for the disparity gradient (the autograd formula passes a
  // stand-in with the right shape otherwise, which must not be materialized).
  const Tensor F = need_disparity ? torch::stable::contiguous(features) : features;
  const Tensor D = torch::stable::contiguous(disparity), G = torch::stable::contiguous(grad_output);
  const Kernels& k = kernels_for(active_isa());
  with_storage(dtype, [&](auto tag) {
    using S = decltype(tag);
    Pointers<S> p{need_disparity ? in_ptr<S>(F) : nullptr, in_ptr<S>(D), nullptr, nullptr,
                  in_ptr<S>(G), need_features ? out_ptr<S>(grad_features) : nullptr,
                  need_disparity ? out_ptr<S>(grad_disparity) : nullptr};
    run_rows(k, s, true, backward_of(k, tag), p);
  });
  return {grad_features, grad_disparity};
}

}  // namespace

STABLE_TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("disparity_warp", TORCH_BOX(&forward));
  m.impl("disparity_warp_backward", TORCH_BOX(&backward));
}

}  // namespace disparity_warp
}  // namespace edgestereo
