// CPU entry points of edgestereo_ops::correlation1d and its backward (stable ABI):
// argument checks, contiguous inputs, output allocation, threading; the arithmetic
// is in the per-ISA kernel files.
#include <torch/csrc/stable/library.h>
#include <torch/csrc/stable/ops.h>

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

Shape check_args(const Tensor& left, const Tensor& right, int64_t max_disp,
                 int64_t min_disp, int64_t stride, int64_t groups) {
  check_float_tensor(left, "left", 4, "[B, C, H, W]");
  check_float_tensor(right, "right", 4, "[B, C, H, W]");
  check_like(left, "left", right, "right");
  ES_CHECK_VALUE(max_disp >= min_disp, "max_disp: expected max_disp >= min_disp (", min_disp,
                 "), got ", max_disp);
  ES_CHECK_VALUE(stride >= 1, "stride: expected an int >= 1, got ", stride);
  ES_CHECK_VALUE(groups >= 1, "groups: expected an int >= 1, got ", groups);
  const int64_t C = left.size(1);
  ES_CHECK_VALUE(C >= 1, "left: expected at least one channel (C >= 1), got C = 0");
  ES_CHECK_VALUE(C % groups == 0, "groups: expected a divisor of the channel count C = ", C,
                 ", got ", groups);
  return Shape{left.size(0), C,      left.size(2), left.size(3),
               groups,       min_disp, stride,     (max_disp - min_disp) / stride + 1};
}

// Work items are image rows, in chunks of at most 8 (at least ~8 chunks per thread,
// so a thread slowed by a busy core does not hold the other up). Within an item the
// row copies prefetch their rows 2 channels ahead (kernel_impl.h: measured, the main
// size's two row copies 13.5 -> 11.7 ms on one thread); prefetching the next item's
// rows during the tiles was measured to cost as much as it saved, and is not done.
template <class Fn>
void run_items(int64_t items, Fn kernel) {
  const int64_t chunk = items / (8 * num_threads());
  parallel_chunks(items, chunk > 8 ? 8 : chunk, [&] { return kernel; });
}

Tensor forward(Tensor left, Tensor right, int64_t max_disp, int64_t min_disp, int64_t stride,
               int64_t groups) {
  const Shape s = check_args(left, right, max_disp, min_disp, stride, groups);
  const ScalarType dtype = left.scalar_type();
  Tensor out = empty_output({s.B, s.G, s.D, s.H, s.W}, dtype);
  if (out.numel() == 0) return out;
  const Tensor L = torch::stable::contiguous(left), R = torch::stable::contiguous(right);
  const Kernels& k = kernels_for(active_isa());
  const int64_t items = k.forward_items(s, static_cast<int64_t>(L.element_size()));
  with_storage(dtype, [&](auto tag) {
    using S = decltype(tag);
    Pointers<S> p{in_ptr<S>(L), in_ptr<S>(R), out_ptr<S>(out), nullptr, nullptr, nullptr};
    const auto fn = forward_of(k, tag);
    run_items(items, [&](int64_t b, int64_t e) { fn(s, p, b, e); });
  });
  return out;
}

std::tuple<Tensor, Tensor> backward(Tensor grad_output, Tensor left, Tensor right,
                                    int64_t max_disp, int64_t min_disp, int64_t stride,
                                    int64_t groups, bool need_left, bool need_right) {
  const Shape s = check_args(left, right, max_disp, min_disp, stride, groups);
  check_float_tensor(grad_output, "grad_output", 5, "[B, G, D, H, W]");
  check_like(left, "left", grad_output, "grad_output", /*same_shape=*/false);
  const int64_t want[] = {s.B, s.G, s.D, s.H, s.W};
  ES_CHECK_VALUE(equal(grad_output.sizes(), want),
                 "grad_output: expected shape ", Sizes{want}, ", got ", sizes_of(grad_output));
  const ScalarType dtype = left.scalar_type();
  Tensor grad_left = need_left ? empty_output({s.B, s.C, s.H, s.W}, dtype) : empty_cpu({0}, dtype);
  Tensor grad_right =
      need_right ? empty_output({s.B, s.C, s.H, s.W}, dtype) : empty_cpu({0}, dtype);
  if ((!need_left && !need_right) || left.numel() == 0) return {grad_left, grad_right};
  if (s.D == 0 || grad_output.numel() == 0) {
    if (need_left) torch::stable::zero_(grad_left);
    if (need_right) torch::stable::zero_(grad_right);
    return {grad_left, grad_right};
  }
  const Tensor L = torch::stable::contiguous(left), R = torch::stable::contiguous(right),
               G = torch::stable::contiguous(grad_output);
  const Kernels& k = kernels_for(active_isa());
  const int64_t items = k.backward_items(s, static_cast<int64_t>(L.element_size()));
  with_storage(dtype, [&](auto tag) {
    using S = decltype(tag);
    Pointers<S> p{in_ptr<S>(L), in_ptr<S>(R), nullptr, in_ptr<S>(G),
                  need_left ? out_ptr<S>(grad_left) : nullptr,
                  need_right ? out_ptr<S>(grad_right) : nullptr};
    const auto fn = backward_of(k, tag);
    run_items(items, [&](int64_t b, int64_t e) { fn(s, p, b, e); });
  });
  return {grad_left, grad_right};
}

}  // namespace

STABLE_TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("correlation1d", TORCH_BOX(&forward));
  m.impl("correlation1d_backward", TORCH_BOX(&backward));
}

}  // namespace correlation1d
}  // namespace edgestereo
