// CPU entry points of edgestereo_ops::edge_aware_smoothness and its backward:
// argument checks, contiguous inputs, allocation, threading and the final (ordered)
// sum of the per-block partial sums; the arithmetic is in the per-ISA kernel files.
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <ATen/ops/ne.h>
#include <ATen/ops/zeros.h>
#include <c10/util/string_view.h>
#include <torch/library.h>

#include <optional>
#include <tuple>

#include "common.h"
#include "isa.h"
#include "smoothness/kernel.h"

namespace edgestereo {
namespace smoothness {

// Block sizes depend on the shape only (see kernel.h): ~8K pixels per forward item,
// at most kMaxForwardItems items; ~16K pixels and >= 8 rows per backward item (each
// backward item recomputes the y-terms of the row above it).
int64_t forward_rows_per_item(const Shape& s) {
  const int64_t rows = s.B * s.H, W = s.W > 0 ? s.W : 1;
  int64_t r = (8192 + W - 1) / W;
  const int64_t r_cap = (rows + kMaxForwardItems - 1) / kMaxForwardItems;
  if (r < r_cap) r = r_cap;
  return r > 0 ? r : 1;
}

int64_t backward_rows_per_item(const Shape& s) {
  const int64_t W = s.W > 0 ? s.W : 1;
  const int64_t r = (16384 + W - 1) / W;
  return r > 8 ? r : 8;
}

namespace {

// Pixels one thread should have before a second one is woken: below this, a fork
// costs more than it saves.
constexpr int64_t kForwardPixelsPerThread = 48 * 1024;
constexpr int64_t kBackwardPixelsPerThread = 24 * 1024;

enum class Reduction { mean, sum, none };

Reduction check_args(const at::Tensor& disparity, const at::Tensor& edge, double beta,
                     const std::optional<at::Tensor>& mask, c10::string_view reduction) {
  check_float_tensor(disparity, "disparity", 4, "[B, 1, H, W]");
  TORCH_CHECK_VALUE(disparity.size(1) == 1,
                    "disparity: expected one channel [B, 1, H, W], got shape ", disparity.sizes());
  check_float_tensor(edge, "edge", 4, "[B, 1, H, W]");
  check_like(disparity, "disparity", edge, "edge");
  TORCH_CHECK_VALUE(beta >= 0, "beta: expected beta >= 0, got ", beta);  // also rejects NaN
  if (mask.has_value() && mask->defined()) {
    const at::Tensor& m = *mask;
    TORCH_CHECK_VALUE(m.sizes() == disparity.sizes(), "mask: expected the shape of disparity ",
                      disparity.sizes(), ", got ", m.sizes());
    TORCH_CHECK_VALUE(m.device() == disparity.device(), "mask: expected the device of disparity (",
                      disparity.device(), "), got ", m.device());
    TORCH_CHECK_TYPE(m.scalar_type() == at::kBool || at::isFloatingType(m.scalar_type()),
                     "mask: expected a bool or floating tensor, got ", m.scalar_type());
  }
  if (reduction == "mean") return Reduction::mean;
  if (reduction == "sum") return Reduction::sum;
  if (reduction == "none") return Reduction::none;
  TORCH_CHECK_VALUE(false, "reduction: expected one of ('mean', 'sum', 'none'), got '",
                    std::string(reduction), "'");
}

// The mask as contiguous bytes, nonzero where valid (a float mask is valid where
// nonzero, as mask.bool()); undefined without a mask.
at::Tensor valid_bytes(const std::optional<at::Tensor>& mask) {
  if (!mask.has_value() || !mask->defined()) return at::Tensor();
  if (mask->scalar_type() == at::kBool) return mask->contiguous();
  return at::ne(*mask, 0).contiguous();
}

const uint8_t* bytes_of(const at::Tensor& valid) {
  return valid.defined() ? reinterpret_cast<const uint8_t*>(valid.const_data_ptr<bool>())
                         : nullptr;
}

int64_t grain(int64_t pixels_per_thread, int64_t rows_per_item, int64_t W) {
  const int64_t per_item = rows_per_item * (W > 0 ? W : 1);
  const int64_t g = (pixels_per_thread + per_item - 1) / per_item;
  return g > 0 ? g : 1;
}

template <class T>
at::Tensor forward_typed(const Shape& s, const at::Tensor& D, const at::Tensor& E,
                         const at::Tensor& valid, double beta, Reduction red) {
  const Kernels& k = kernels_for(active_isa());
  auto fwd = [&k](const Shape& sh, const ForwardArgs<T>& a, int64_t b, int64_t e) {
    if constexpr (sizeof(T) == 4) {
      k.forward_f32(sh, a, b, e);
    } else {
      k.forward_f64(sh, a, b, e);
    }
  };
  ForwardArgs<T> a{D.const_data_ptr<T>(), E.const_data_ptr<T>(), bytes_of(valid), T(-beta),
                   forward_rows_per_item(s), nullptr, nullptr, nullptr};
  const int64_t rows = s.B * s.H, items = (rows + a.rows_per_item - 1) / a.rows_per_item;
  const int64_t g = grain(kForwardPixelsPerThread, a.rows_per_item, s.W);
  if (red == Reduction::none) {
    at::Tensor out = at::empty({s.B, 1, s.H, s.W}, D.options());
    a.out = out.mutable_data_ptr<T>();
    at::parallel_for(0, items, g, [&](int64_t b, int64_t e) { fwd(s, a, b, e); });
    return out;
  }
  // One partial sum per fixed block, added in block order by this thread: the same
  // bits for any thread count.
  double partial[kMaxForwardItems];
  int64_t count[kMaxForwardItems];
  const bool counting = valid.defined() && red == Reduction::mean;
  a.partial = partial;
  a.count = counting ? count : nullptr;
  at::parallel_for(0, items, g, [&](int64_t b, int64_t e) { fwd(s, a, b, e); });
  double total = 0.0;
  for (int64_t i = 0; i < items; ++i) total += partial[i];
  if (red == Reduction::mean) {
    int64_t n = s.B * s.H * s.W;
    if (counting) {
      n = 0;
      for (int64_t i = 0; i < items; ++i) n += count[i];
    }
    total = n > 0 ? total / double(n) : 0.0;  // no valid pixel: 0, not 0/0
  }
  at::Tensor out = at::empty({}, D.options());
  *out.mutable_data_ptr<T>() = T(total);
  return out;
}

at::Tensor forward(const at::Tensor& disparity, const at::Tensor& edge, double beta,
                   const std::optional<at::Tensor>& mask, c10::string_view reduction) {
  const Reduction red = check_args(disparity, edge, beta, mask, reduction);
  const Shape s{disparity.size(0), disparity.size(2), disparity.size(3)};
  if (disparity.numel() == 0) {
    return red == Reduction::none ? at::empty(disparity.sizes(), disparity.options())
                                  : at::zeros({}, disparity.options());
  }
  const at::Tensor D = disparity.contiguous(), E = edge.contiguous(), valid = valid_bytes(mask);
  if (D.scalar_type() == at::kFloat) return forward_typed<float>(s, D, E, valid, beta, red);
  return forward_typed<double>(s, D, E, valid, beta, red);
}

template <class T>
void backward_typed(const Shape& s, const at::Tensor& G, const at::Tensor& D, const at::Tensor& E,
                    const at::Tensor& valid, double beta, Reduction red, at::Tensor* grad_d,
                    at::Tensor* grad_e) {
  const Kernels& k = kernels_for(active_isa());
  BackwardArgs<T> a{D.const_data_ptr<T>(), E.const_data_ptr<T>(), bytes_of(valid), T(-beta),
                    backward_rows_per_item(s), nullptr, T(0),
                    grad_d ? grad_d->mutable_data_ptr<T>() : nullptr,
                    grad_e ? grad_e->mutable_data_ptr<T>() : nullptr};
  if (red == Reduction::none) {
    a.grad_out = G.const_data_ptr<T>();
  } else {
    double scale = double(*G.const_data_ptr<T>());
    if (red == Reduction::mean) {
      const int64_t n =
          valid.defined() ? k.count_valid(bytes_of(valid), valid.numel()) : s.B * s.H * s.W;
      // No valid pixel: no term exists and the loss is the constant 0.
      scale = n > 0 ? scale / double(n) : 0.0;
    }
    a.scale = T(scale);
  }
  const int64_t rows = s.B * s.H, items = (rows + a.rows_per_item - 1) / a.rows_per_item;
  const int64_t g = grain(kBackwardPixelsPerThread, a.rows_per_item, s.W);
  at::parallel_for(0, items, g, [&](int64_t b, int64_t e) {
    if constexpr (sizeof(T) == 4) {
      k.backward_f32(s, a, b, e);
    } else {
      k.backward_f64(s, a, b, e);
    }
  });
}

std::tuple<at::Tensor, at::Tensor> backward(const at::Tensor& grad_output,
                                            const at::Tensor& disparity, const at::Tensor& edge,
                                            double beta, const std::optional<at::Tensor>& mask,
                                            c10::string_view reduction, bool need_disparity,
                                            bool need_edge) {
  const Reduction red = check_args(disparity, edge, beta, mask, reduction);
  TORCH_CHECK_TYPE(grad_output.scalar_type() == disparity.scalar_type(),
                   "grad_output: expected the dtype of disparity (", disparity.scalar_type(),
                   "), got ", grad_output.scalar_type());
  TORCH_CHECK_VALUE(grad_output.device() == disparity.device(),
                    "grad_output: expected the device of disparity (", disparity.device(),
                    "), got ", grad_output.device());
  if (red == Reduction::none) {
    TORCH_CHECK_VALUE(grad_output.sizes() == disparity.sizes(),
                      "grad_output: expected the shape of disparity ", disparity.sizes(),
                      " for reduction 'none', got ", grad_output.sizes());
  } else {
    TORCH_CHECK_VALUE(grad_output.dim() == 0, "grad_output: expected a 0-D tensor for reduction '",
                      std::string(reduction), "', got shape ", grad_output.sizes());
  }
  const auto opts = disparity.options();
  at::Tensor grad_d = need_disparity ? at::empty(disparity.sizes(), opts) : at::empty({0}, opts);
  at::Tensor grad_e = need_edge ? at::empty(disparity.sizes(), opts) : at::empty({0}, opts);
  if ((!need_disparity && !need_edge) || disparity.numel() == 0) return {grad_d, grad_e};
  const Shape s{disparity.size(0), disparity.size(2), disparity.size(3)};
  const at::Tensor D = disparity.contiguous(), E = edge.contiguous(), valid = valid_bytes(mask);
  const at::Tensor G = red == Reduction::none ? grad_output.contiguous() : grad_output;
  if (D.scalar_type() == at::kFloat) {
    backward_typed<float>(s, G, D, E, valid, beta, red, need_disparity ? &grad_d : nullptr,
                          need_edge ? &grad_e : nullptr);
  } else {
    backward_typed<double>(s, G, D, E, valid, beta, red, need_disparity ? &grad_d : nullptr,
                           need_edge ? &grad_e : nullptr);
  }
  return {grad_d, grad_e};
}

}  // namespace

TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("edge_aware_smoothness", &forward);
  m.impl("edge_aware_smoothness_backward", &backward);
}

}  // namespace smoothness
}  // namespace edgestereo
