// CPU entry points of edgestereo_ops::disparity_warp and its backward: argument
// checks, contiguous inputs, output allocation, threading over rows; the arithmetic
// is in the per-ISA kernel files.
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <torch/library.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <tuple>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "common.h"
#include "disparity_warp/kernel.h"
#include "isa.h"

namespace edgestereo {
namespace disparity_warp {
namespace {

Shape check_args(const at::Tensor& features, const at::Tensor& disparity,
                 const std::string& padding_mode) {
  check_float_tensor(features, "features", 4, "[B, C, H, W]");
  check_float_tensor(disparity, "disparity", 4, "[B, 1, H, W]");
  check_like(features, "features", disparity, "disparity", /*same_shape=*/false);
  const int64_t B = features.size(0), C = features.size(1), H = features.size(2),
                W = features.size(3);
  TORCH_CHECK_VALUE(disparity.size(1) == 1, "disparity: expected one channel [B, 1, H, W], got shape ",
                    disparity.sizes());
  TORCH_CHECK_VALUE(disparity.size(0) == B && disparity.size(2) == H && disparity.size(3) == W,
                    "disparity: expected shape [", B, ", 1, ", H, ", ", W,
                    "] to match features ", features.sizes(), ", got ", disparity.sizes());
  TORCH_CHECK_VALUE(padding_mode == "zeros" || padding_mode == "border",
                    "padding_mode: expected one of ('zeros', 'border'), got '", padding_mode, "'");
  return Shape{B, C, H, W, padding_mode == "border"};
}

// A fresh output of tens of MB is faulted in 4 KB pages at its first write, which on
// this VM costs more than the warp itself (a 64 MB clone takes twice a copy into an
// existing tensor). Before the kernel touches such an output, ask for transparent huge
// pages on its 2 MB-aligned interior: the hint torch's own THP_MEM_ALLOC_ENABLE=1 gives
// every allocation. Only above 32 MB, glibc's largest mmap threshold, so the range is
// the tensor's own mapping (freed with it) and never a part of the shared heap; the
// kernel ignores the hint where THP is off. EDGESTEREO_NO_HUGEPAGES=1 turns it off.
void advise_huge_pages(const at::Tensor& t) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  static const bool off = std::getenv("EDGESTEREO_NO_HUGEPAGES") != nullptr;
  const uintptr_t huge = uintptr_t(2) << 20;
  if (off || t.nbytes() < (size_t(32) << 20)) return;
  const uintptr_t begin = reinterpret_cast<uintptr_t>(t.data_ptr());
  const uintptr_t first = (begin + huge - 1) & ~(huge - 1);
  const uintptr_t last = (begin + t.nbytes()) & ~(huge - 1);
  if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#else
  (void)t;
#endif
}

const Kernels& kernels() { return select_kernels(kernels_portable, kernels_avx2, kernels_avx512); }

// Rows are the work items. Threads take chunks of rows from a shared counter instead of
// a fixed split, so a thread slowed down (a busy core) does not hold the others up;
// every row is computed the same way whichever thread takes it, so results do not
// depend on the schedule. A chunk carries ~64k elements of work, and there are at
// least ~8 chunks per thread.
template <class T, class Fn>
void run_rows(const Shape& s, bool backward, Fn kernel, const Pointers<T>& p) {
  const Kernels& k = kernels();
  const int64_t bytes = k.scratch_bytes(s, sizeof(T), backward);
  const int64_t rows = s.B * s.H, threads = at::get_num_threads();
  const int64_t per_row = (s.C + 1) * s.W;
  int64_t chunk = (int64_t(1) << 16) / (per_row > 0 ? per_row : 1);
  const int64_t spread = rows / (8 * threads);
  chunk = chunk > spread ? spread : chunk;
  chunk = chunk < 1 ? 1 : chunk;
  std::atomic<int64_t> next{0};
  const int64_t workers = (rows + chunk - 1) / chunk < threads ? (rows + chunk - 1) / chunk : threads;
  at::parallel_for(0, workers, 1, [&](int64_t, int64_t) {
    at::Tensor scratch = at::empty({bytes}, at::TensorOptions().dtype(at::kByte));
    for (;;) {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= rows) break;
      kernel(s, p, scratch.data_ptr(), begin, begin + chunk < rows ? begin + chunk : rows);
    }
  });
}

std::tuple<at::Tensor, at::Tensor> forward(const at::Tensor& features,
                                           const at::Tensor& disparity,
                                           std::string padding_mode, bool return_mask) {
  const Shape s = check_args(features, disparity, padding_mode);
  at::Tensor out = at::empty({s.B, s.C, s.H, s.W}, features.options());
  at::Tensor mask = return_mask ? at::empty({s.B, 1, s.H, s.W}, features.options())
                                : at::empty({0}, features.options());
  if (s.B * s.H * s.W == 0) return {out, mask};
  advise_huge_pages(out);
  const at::Tensor F = features.contiguous(), D = disparity.contiguous();
  const Kernels& k = kernels();
  if (F.scalar_type() == at::kFloat) {
    Pointers<float> p{F.data_ptr<float>(), D.data_ptr<float>(), out.data_ptr<float>(),
                      return_mask ? mask.data_ptr<float>() : nullptr, nullptr, nullptr, nullptr};
    run_rows(s, false, k.forward_f32, p);
  } else {
    Pointers<double> p{F.data_ptr<double>(), D.data_ptr<double>(), out.data_ptr<double>(),
                       return_mask ? mask.data_ptr<double>() : nullptr, nullptr, nullptr,
                       nullptr};
    run_rows(s, false, k.forward_f64, p);
  }
  return {out, mask};
}

std::tuple<at::Tensor, at::Tensor> backward(const at::Tensor& grad_output,
                                            const at::Tensor& features,
                                            const at::Tensor& disparity,
                                            std::string padding_mode, bool need_features,
                                            bool need_disparity) {
  const Shape s = check_args(features, disparity, padding_mode);
  check_float_tensor(grad_output, "grad_output", 4, "[B, C, H, W]");
  check_like(features, "features", grad_output, "grad_output");
  at::Tensor grad_features = need_features ? at::empty({s.B, s.C, s.H, s.W}, features.options())
                                           : at::empty({0}, features.options());
  at::Tensor grad_disparity = need_disparity ? at::empty({s.B, 1, s.H, s.W}, features.options())
                                             : at::empty({0}, features.options());
  if ((!need_features && !need_disparity) || s.B * s.H * s.W == 0) {
    return {grad_features, grad_disparity};
  }
  // features is only read for the disparity gradient (the autograd formula passes a
  // stand-in with the right shape otherwise, which must not be materialized).
  const at::Tensor F = need_disparity ? features.contiguous() : at::Tensor();
  if (need_features) advise_huge_pages(grad_features);
  const at::Tensor D = disparity.contiguous(), G = grad_output.contiguous();
  const Kernels& k = kernels();
  if (features.scalar_type() == at::kFloat) {
    Pointers<float> p{need_disparity ? F.data_ptr<float>() : nullptr, D.data_ptr<float>(),
                      nullptr, nullptr, G.data_ptr<float>(),
                      need_features ? grad_features.data_ptr<float>() : nullptr,
                      need_disparity ? grad_disparity.data_ptr<float>() : nullptr};
    run_rows(s, true, k.backward_f32, p);
  } else {
    Pointers<double> p{need_disparity ? F.data_ptr<double>() : nullptr, D.data_ptr<double>(),
                       nullptr, nullptr, G.data_ptr<double>(),
                       need_features ? grad_features.data_ptr<double>() : nullptr,
                       need_disparity ? grad_disparity.data_ptr<double>() : nullptr};
    run_rows(s, true, k.backward_f64, p);
  }
  return {grad_features, grad_disparity};
}

}  // namespace

TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("disparity_warp", &forward);
  m.impl("disparity_warp_backward", &backward);
}

}  // namespace disparity_warp
}  // namespace edgestereo
