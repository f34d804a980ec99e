// CPU entry points of edgestereo_ops::correlation1d and its backward: argument
// checks, contiguous inputs, output allocation, threading; the arithmetic is in
// the per-ISA kernel files.
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <ATen/ops/zeros.h>
#include <torch/library.h>

#include <cstdint>
#include <tuple>

#include "common.h"
#include "correlation1d/kernel.h"
#include "isa.h"
#include "output_cache.h"
#include "parallel.h"

namespace edgestereo {
namespace correlation1d {
namespace {

Shape check_args(const at::Tensor& left, const at::Tensor& right, int64_t max_disp,
                 int64_t min_disp, int64_t stride, int64_t groups) {
  check_float_tensor(left, "left", 4, "[B, C, H, W]");
  check_float_tensor(right, "right", 4, "[B, C, H, W]");
  check_like(left, "left", right, "right");
  TORCH_CHECK_VALUE(max_disp >= min_disp, "max_disp: expected max_disp >= min_disp (", min_disp,
                    "), got ", max_disp);
  TORCH_CHECK_VALUE(stride >= 1, "stride: expected an int >= 1, got ", stride);
  TORCH_CHECK_VALUE(groups >= 1, "groups: expected an int >= 1, got ", groups);
  const int64_t C = left.size(1);
  TORCH_CHECK_VALUE(C >= 1, "left: expected at least one channel (C >= 1), got C = 0");
  TORCH_CHECK_VALUE(C % groups == 0, "groups: expected a divisor of the channel count C = ", C,
                    ", got ", groups);
  return Shape{left.size(0), C,      left.size(2), left.size(3),
               groups,       min_disp, stride,     (max_disp - min_disp) / stride + 1};
}

// Work items are image rows, in chunks of a few (at least ~8 chunks per thread):
// the kernels prefetch the next row of their chunk while computing one.
template <class Fn>
void run_items(int64_t items, Fn kernel) {
  const int64_t chunk = items / (8 * at::get_num_threads());
  parallel_chunks(items, chunk > 8 ? 8 : chunk, [&] { return kernel; });
}

at::Tensor forward(const at::Tensor& left, const at::Tensor& right, int64_t max_disp,
                   int64_t min_disp, int64_t stride, int64_t groups) {
  const Shape s = check_args(left, right, max_disp, min_disp, stride, groups);
  at::Tensor out = empty_output({s.B, s.G, s.D, s.H, s.W}, left.options());
  if (out.numel() == 0) return out;
  const at::Tensor L = left.contiguous(), R = right.contiguous();
  const Kernels& k = kernels_for(active_isa());
  const int64_t items = k.forward_items(s, L.element_size());
  if (L.scalar_type() == at::kFloat) {
    Pointers<float> p{L.data_ptr<float>(), R.data_ptr<float>(), out.data_ptr<float>(),
                      nullptr, nullptr, nullptr};
    run_items(items, [&](int64_t b, int64_t e) { k.forward_f32(s, p, b, e); });
  } else {
    Pointers<double> p{L.data_ptr<double>(), R.data_ptr<double>(), out.data_ptr<double>(),
                       nullptr, nullptr, nullptr};
    run_items(items, [&](int64_t b, int64_t e) { k.forward_f64(s, p, b, e); });
  }
  return out;
}

std::tuple<at::Tensor, at::Tensor> backward(const at::Tensor& grad_output,
                                            const at::Tensor& left, const at::Tensor& right,
                                            int64_t max_disp, int64_t min_disp, int64_t stride,
                                            int64_t groups, bool need_left, bool need_right) {
  const Shape s = check_args(left, right, max_disp, min_disp, stride, groups);
  check_float_tensor(grad_output, "grad_output", 5, "[B, G, D, H, W]");
  check_like(left, "left", grad_output, "grad_output", /*same_shape=*/false);
  TORCH_CHECK_VALUE(grad_output.sizes() == at::IntArrayRef({s.B, s.G, s.D, s.H, s.W}),
                    "grad_output: expected shape [", s.B, ", ", s.G, ", ", s.D, ", ", s.H, ", ",
                    s.W, "], got ", grad_output.sizes());
  at::Tensor grad_left = need_left ? empty_output({s.B, s.C, s.H, s.W}, left.options())
                                   : at::empty({0}, left.options());
  at::Tensor grad_right = need_right ? empty_output({s.B, s.C, s.H, s.W}, left.options())
                                     : at::empty({0}, left.options());
  if ((!need_left && !need_right) || left.numel() == 0) return {grad_left, grad_right};
  if (s.D == 0 || grad_output.numel() == 0) {
    if (need_left) grad_left.zero_();
    if (need_right) grad_right.zero_();
    return {grad_left, grad_right};
  }
  const at::Tensor L = left.contiguous(), R = right.contiguous(), G = grad_output.contiguous();
  const Kernels& k = kernels_for(active_isa());
  const int64_t items = k.backward_items(s, L.element_size());
  if (L.scalar_type() == at::kFloat) {
    Pointers<float> p{L.data_ptr<float>(), R.data_ptr<float>(), nullptr, G.data_ptr<float>(),
                      need_left ? grad_left.data_ptr<float>() : nullptr,
                      need_right ? grad_right.data_ptr<float>() : nullptr};
    run_items(items, [&](int64_t b, int64_t e) { k.backward_f32(s, p, b, e); });
  } else {
    Pointers<double> p{L.data_ptr<double>(), R.data_ptr<double>(), nullptr, G.data_ptr<double>(),
                       need_left ? grad_left.data_ptr<double>() : nullptr,
                       need_right ? grad_right.data_ptr<double>() : nullptr};
    run_items(items, [&](int64_t b, int64_t e) { k.backward_f64(s, p, b, e); });
  }
  return {grad_left, grad_right};
}

}  // namespace

TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("correlation1d", &forward);
  m.impl("correlation1d_backward", &backward);
}

}  // namespace correlation1d
}  // namespace edgestereo
