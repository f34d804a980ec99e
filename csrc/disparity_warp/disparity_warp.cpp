// CPU entry points of edgestereo_ops::disparity_warp and its backward: argument
// checks, contiguous inputs, output allocation, threading over rows; the arithmetic
// is in the per-ISA kernel files.
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <torch/library.h>

#include <cstdint>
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

// Rows are the work items (csrc/parallel.h); a chunk carries ~64k elements of work,
// and there are at least ~8 chunks per thread. Each worker has its own scratch, sized
// by the table `k` whose `kernel` runs: the caller looks the table up once, so a
// concurrent set_cpu_capability() cannot size the scratch for another path.
template <class T, class Fn>
void run_rows(const Kernels& k, const Shape& s, bool backward, Fn kernel, const Pointers<T>& p) {
  const int64_t bytes = k.scratch_bytes(s, sizeof(T), backward);
  const int64_t rows = s.B * s.H, per_row = (s.C + 1) * s.W;
  const int64_t by_work = (int64_t(1) << 16) / (per_row > 0 ? per_row : 1);
  const int64_t spread = rows / (8 * at::get_num_threads());
  parallel_chunks(rows, by_work < spread ? by_work : spread, [&] {
    at::Tensor scratch = at::empty({bytes}, at::TensorOptions().dtype(at::kByte));
    return [&s, &p, kernel, scratch](int64_t begin, int64_t end) {
      kernel(s, p, scratch.data_ptr(), begin, end);
    };
  });
}

std::tuple<at::Tensor, at::Tensor> forward(const at::Tensor& features,
                                           const at::Tensor& disparity,
                                           std::string padding_mode, bool return_mask) {
  const Shape s = check_args(features, disparity, padding_mode);
  at::Tensor out = empty_output({s.B, s.C, s.H, s.W}, features.options());
  at::Tensor mask = return_mask ? empty_output({s.B, 1, s.H, s.W}, features.options())
                                : at::empty({0}, features.options());
  if (s.B * s.H * s.W == 0) return {out, mask};
  const at::Tensor F = features.contiguous(), D = disparity.contiguous();
  const Kernels& k = kernels_for(active_isa());
  if (F.scalar_type() == at::kFloat) {
    Pointers<float> p{F.data_ptr<float>(), D.data_ptr<float>(), out.data_ptr<float>(),
                      return_mask ? mask.data_ptr<float>() : nullptr, nullptr, nullptr, nullptr};
    run_rows(k, s, false, k.forward_f32, p);
  } else {
    Pointers<double> p{F.data_ptr<double>(), D.data_ptr<double>(), out.data_ptr<double>(),
                       return_mask ? mask.data_ptr<double>() : nullptr, nullptr, nullptr,
                       nullptr};
    run_rows(k, s, false, k.forward_f64, p);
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
  at::Tensor grad_features = need_features ? empty_output({s.B, s.C, s.H, s.W}, features.options())
                                           : at::empty({0}, features.options());
  at::Tensor grad_disparity = need_disparity ? empty_output({s.B, 1, s.H, s.W}, features.options())
                                             : at::empty({0}, features.options());
  if ((!need_features && !need_disparity) || s.B * s.H * s.W == 0) {
    return {grad_features, grad_disparity};
  }
  // features is only read for the disparity gradient (the autograd formula passes a
  // stand-in with the right shape otherwise, which must not be materialized).
  const at::Tensor F = need_disparity ? features.contiguous() : at::Tensor();
  const at::Tensor D = disparity.contiguous(), G = grad_output.contiguous();
  const Kernels& k = kernels_for(active_isa());
  if (features.scalar_type() == at::kFloat) {
    Pointers<float> p{need_disparity ? F.data_ptr<float>() : nullptr, D.data_ptr<float>(),
                      nullptr, nullptr, G.data_ptr<float>(),
                      need_features ? grad_features.data_ptr<float>() : nullptr,
                      need_disparity ? grad_disparity.data_ptr<float>() : nullptr};
    run_rows(k, s, true, k.backward_f32, p);
  } else {
    Pointers<double> p{need_disparity ? F.data_ptr<double>() : nullptr, D.data_ptr<double>(),
                       nullptr, nullptr, G.data_ptr<double>(),
                       need_features ? grad_features.data_ptr<double>() : nullptr,
                       need_disparity ? grad_disparity.data_ptr<double>() : nullptr};
    run_rows(k, s, true, k.backward_f64, p);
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
