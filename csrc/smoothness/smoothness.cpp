// CPU entry points of edgestereo_ops::edge_aware_smoothness and its backward
// (stable ABI): argument checks, contiguous inputs, allocation, threading and the
// final (ordered) sum of the per-block partial sums; the arithmetic is in the
// per-ISA kernel files.
#include <torch/csrc/stable/library.h>
#include <torch/csrc/stable/ops.h>

#include <optional>
#include <string>
#include <tuple>

#include "common.h"
#include "isa.h"
#include "output_cache.h"
#include "parallel.h"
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

bool is_floating(ScalarType t) {
  switch (t) {
    case ScalarType::Half:
    case ScalarType::Float:
    case ScalarType::Double:
    case ScalarType::BFloat16:
    case ScalarType::Float8_e5m2:
    case ScalarType::Float8_e4m3fn:
    case ScalarType::Float8_e5m2fnuz:
    case ScalarType::Float8_e4m3fnuz:
      return true;
    default:
      return false;
  }
}

Reduction check_args(const Tensor& disparity, const Tensor& edge, double beta,
                     const std::optional<Tensor>& mask, const std::string& reduction) {
  check_float_tensor(disparity, "disparity", 4, "[B, 1, H, W]");
  ES_CHECK_VALUE(disparity.size(1) == 1,
                 "disparity: expected one channel [B, 1, H, W], got shape ", sizes_of(disparity));
  check_float_tensor(edge, "edge", 4, "[B, 1, H, W]");
  check_like(disparity, "disparity", edge, "edge");
  ES_CHECK_VALUE(beta >= 0, "beta: expected beta >= 0, got ", beta);  // also rejects NaN
  if (mask.has_value() && mask->defined()) {
    const Tensor& m = *mask;
    ES_CHECK_VALUE(same_sizes(m, disparity), "mask: expected the shape of disparity ",
                   sizes_of(disparity), ", got ", sizes_of(m));
    ES_CHECK_VALUE(m.device() == disparity.device(), "mask: expected the device of disparity (",
                   device_name(disparity.device()), "), got ", device_name(m.device()));
    ES_CHECK_TYPE(m.scalar_type() == ScalarType::Bool || is_floating(m.scalar_type()),
                  "mask: expected a bool or floating tensor, got ", m.scalar_type());
  }
  if (reduction == "mean") return Reduction::mean;
  if (reduction == "sum") return Reduction::sum;
  if (reduction == "none") return Reduction::none;
  throw_value_error(
      str("reduction: expected one of ('mean', 'sum', 'none'), got '", reduction, "'"));
}

// The mask as contiguous bytes, nonzero where valid (a float mask is valid where
// nonzero, as mask.bool(): the conversion to bool is that test); nullopt without a mask.
std::optional<Tensor> valid_bytes(const std::optional<Tensor>& mask) {
  if (!mask.has_value() || !mask->defined()) return std::nullopt;
  if (mask->scalar_type() == ScalarType::Bool) return torch::stable::contiguous(*mask);
  return torch::stable::contiguous(torch::stable::to(*mask, ScalarType::Bool));
}

const uint8_t* bytes_of(const std::optional<Tensor>& valid) {
  return valid ? static_cast<const uint8_t*>(valid->const_data_ptr()) : nullptr;
}

int64_t grain(int64_t pixels_per_thread, int64_t rows_per_item, int64_t W) {
  const int64_t per_item = rows_per_item * (W > 0 ? W : 1);
  const int64_t g = (pixels_per_thread + per_item - 1) / per_item;
  return g > 0 ? g : 1;
}

// S: the storage type, T = compute_t<S> (float for bf16 / fp16: the scalar loss is the
// float32 kernel's, rounded once).
template <class S>
Tensor forward_typed(const Shape& s, const Tensor& D, const Tensor& E,
                     const std::optional<Tensor>& valid, double beta, Reduction red) {
  using T = compute_t<S>;
  const Kernels& k = kernels_for(active_isa());
  const auto fwd = forward_of(k, S{});
  const ScalarType dtype = D.scalar_type();
  ForwardArgs<S> a{in_ptr<S>(D), in_ptr<S>(E), bytes_of(valid), T(-beta),
                   forward_rows_per_item(s), nullptr, nullptr, nullptr};
  const int64_t rows = s.B * s.H, items = (rows + a.rows_per_item - 1) / a.rows_per_item;
  const int64_t g = grain(kForwardPixelsPerThread, a.rows_per_item, s.W);
  if (red == Reduction::none) {
    Tensor out = empty_cpu({s.B, 1, s.H, s.W}, dtype);
    a.out = out_ptr<S>(out);
    parallel_chunks(items, g, [&] { return [&](int64_t b, int64_t e) { fwd(s, a, b, e); }; });
    return out;
  }
  // One partial sum per fixed block, added in block order by this thread: the same
  // bits for any thread count.
  double partial[kMaxForwardItems];
  int64_t count[kMaxForwardItems];
  const bool counting = valid.has_value() && red == Reduction::mean;
  a.partial = partial;
  a.count = counting ? count : nullptr;
  parallel_chunks(items, g, [&] { return [&](int64_t b, int64_t e) { fwd(s, a, b, e); }; });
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
  Tensor out = empty_cpu({}, dtype);
  *out_ptr<S>(out) = from_compute<S>(T(total));
  return out;
}

Tensor forward(Tensor disparity, Tensor edge, double beta, std::optional<Tensor> mask,
               std::string reduction) {
  const Reduction red = check_args(disparity, edge, beta, mask, reduction);
  const Shape s{disparity.size(0), disparity.size(2), disparity.size(3)};
  const ScalarType dtype = disparity.scalar_type();
  if (disparity.numel() == 0) {
    if (red == Reduction::none) return empty_cpu(disparity.sizes(), dtype);
    Tensor zero = empty_cpu({}, dtype);
    return torch::stable::zero_(zero);
  }
  const Tensor D = torch::stable::contiguous(disparity), E = torch::stable::contiguous(edge);
  const std::optional<Tensor> valid = valid_bytes(mask);
  Tensor out;
  with_storage(dtype, [&](auto tag) {
    out = forward_typed<decltype(tag)>(s, D, E, valid, beta, red);
  });
  return out;
}

template <class S>
void backward_typed(const Shape& s, const Tensor& G, const Tensor& D, const Tensor& E,
                    const std::optional<Tensor>& valid, double beta, Reduction red,
                    Tensor* grad_d, Tensor* grad_e) {
  using T = compute_t<S>;
  const Kernels& k = kernels_for(active_isa());
  const auto bwd = backward_of(k, S{});
  BackwardArgs<S> a{in_ptr<S>(D), in_ptr<S>(E), bytes_of(valid), T(-beta),
                    backward_rows_per_item(s), nullptr, T(0),
                    grad_d ? out_ptr<S>(*grad_d) : nullptr,
                    grad_e ? out_ptr<S>(*grad_e) : nullptr};
  if (red == Reduction::none) {
    a.grad_out = in_ptr<S>(G);
  } else {
    double scale = double(to_compute(*in_ptr<S>(G)));
    if (red == Reduction::mean) {
      const int64_t n =
          valid ? k.count_valid(bytes_of(valid), valid->numel()) : s.B * s.H * s.W;
      // No valid pixel: no term exists and the loss is the constant 0.
      scale = n > 0 ? scale / double(n) : 0.0;
    }
    a.scale = T(scale);
  }
  const int64_t rows = s.B * s.H, items = (rows + a.rows_per_item - 1) / a.rows_per_item;
  const int64_t g = grain(kBackwardPixelsPerThread, a.rows_per_item, s.W);
  parallel_chunks(items, g, [&] { return [&](int64_t b, int64_t e) { bwd(s, a, b, e); }; });
}

std::tuple<Tensor, Tensor> backward(Tensor grad_output, Tensor disparity, Tensor edge, double beta,
                                    std::optional<Tensor> mask, std::string reduction,
                                    bool need_disparity, bool need_edge) {
  const Reduction red = check_args(disparity, edge, beta, mask, reduction);
  ES_CHECK_TYPE(grad_output.scalar_type() == disparity.scalar_type(),
                "grad_output: expected the dtype of disparity (", disparity.scalar_type(),
                "), got ", grad_output.scalar_type());
  ES_CHECK_VALUE(grad_output.device() == disparity.device(),
                 "grad_output: expected the device of disparity (",
                 device_name(disparity.device()), "), got ", device_name(grad_output.device()));
  if (red == Reduction::none) {
    ES_CHECK_VALUE(same_sizes(grad_output, disparity),
                   "grad_output: expected the shape of disparity ", sizes_of(disparity),
                   " for reduction 'none', got ", sizes_of(grad_output));
  } else {
    ES_CHECK_VALUE(grad_output.dim() == 0, "grad_output: expected a 0-D tensor for reduction '",
                   reduction, "', got shape ", sizes_of(grad_output));
  }
  const ScalarType dtype = disparity.scalar_type();
  Tensor grad_d = need_disparity ? empty_cpu(disparity.sizes(), dtype) : empty_cpu({0}, dtype);
  Tensor grad_e = need_edge ? empty_cpu(disparity.sizes(), dtype) : empty_cpu({0}, dtype);
  if ((!need_disparity && !need_edge) || disparity.numel() == 0) return {grad_d, grad_e};
  const Shape s{disparity.size(0), disparity.size(2), disparity.size(3)};
  const Tensor D = torch::stable::contiguous(disparity), E = torch::stable::contiguous(edge);
  const std::optional<Tensor> valid = valid_bytes(mask);
  const Tensor G = red == Reduction::none ? torch::stable::contiguous(grad_output) : grad_output;
  with_storage(dtype, [&](auto tag) {
    backward_typed<decltype(tag)>(s, G, D, E, valid, beta, red,
                                  need_disparity ? &grad_d : nullptr,
                                  need_edge ? &grad_e : nullptr);
  });
  return {grad_d, grad_e};
}

}  // namespace

STABLE_TORCH_LIBRARY_IMPL(edgestereo_ops, CPU, m) {
  m.impl("edge_aware_smoothness", TORCH_BOX(&forward));
  m.impl("edge_aware_smoothness_backward", TORCH_BOX(&backward));
}

}  // namespace smoothness
}  // namespace edgestereo
