// What every entry point shares, on torch's stable ABI (torch/csrc/stable):
// errors that reach Python as ValueError / TypeError, their message formatting,
// and the input checks of the ops' CPU kernels. The Python wrappers run the same
// checks first (edgestereo_ops/_checks.py); these guard direct calls of the
// dispatcher ops (torch.ops.edgestereo_ops.*). Each message names the argument.
#pragma once

#include <torch/csrc/stable/tensor.h>

#include <cstdint>
#include <sstream>
#include <string>

#include "half.h"

namespace edgestereo {

using torch::stable::Tensor;
using torch::headeronly::ScalarType;

// The stable ABI has no typed torch errors (c10::ValueError lives in libc10), so
// these throw pybind11's value_error / type_error, which pybind11's translator, where
// torch's Python bindings call an op, turns into ValueError / TypeError; any other
// caller sees a std::runtime_error with the same message. Defined in common.cpp.
[[noreturn]] void throw_value_error(const std::string& message);
[[noreturn]] void throw_type_error(const std::string& message);

// Message formatting as ATen prints: shapes as [1, 2, 3], dtypes as Float,
// devices as cpu / cuda:0.
struct Sizes {
  torch::headeronly::IntHeaderOnlyArrayRef values;
};
inline Sizes sizes_of(const Tensor& t) { return {t.sizes()}; }
std::ostream& operator<<(std::ostream& os, const Sizes& s);
std::string device_name(const torch::stable::Device& d);

template <class... Args>
std::string str(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}

}  // namespace edgestereo

// Lazy like TORCH_CHECK: the message is only built when the check fails.
#define ES_CHECK_VALUE(cond, ...) \
  if (!(cond)) ::edgestereo::throw_value_error(::edgestereo::str(__VA_ARGS__))
#define ES_CHECK_TYPE(cond, ...) \
  if (!(cond)) ::edgestereo::throw_type_error(::edgestereo::str(__VA_ARGS__))

namespace edgestereo {

// (HeaderOnlyArrayRef has no operator== before torch 2.11.)
inline bool equal(torch::headeronly::IntHeaderOnlyArrayRef a,
                  torch::headeronly::IntHeaderOnlyArrayRef b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i] != b[i]) return false;
  }
  return true;
}
inline bool same_sizes(const Tensor& a, const Tensor& b) { return equal(a.sizes(), b.sizes()); }

inline void check_float_tensor(const Tensor& t, const char* name, int64_t ndim,
                               const char* layout) {
  ES_CHECK_VALUE(t.dim() == ndim, name, ": expected a ", ndim, "-D tensor ", layout,
                 ", got shape ", sizes_of(t));
  // The kernels' storage types (bfloat16 / float16 are computed in float32).
  const ScalarType st = t.scalar_type();
  ES_CHECK_TYPE(st == ScalarType::Float || st == ScalarType::Double ||
                    st == ScalarType::BFloat16 || st == ScalarType::Half,
                name, ": expected dtype float32, float64, bfloat16 or float16, got ", st);
  ES_CHECK_VALUE(t.is_cpu(), name, ": expected a CPU tensor, got device ",
                 device_name(t.device()));
}

inline void check_like(const Tensor& ref, const char* ref_name, const Tensor& t,
                       const char* name, bool same_shape = true) {
  ES_CHECK_TYPE(t.scalar_type() == ref.scalar_type(), name, ": expected the dtype of ", ref_name,
                " (", ref.scalar_type(), "), got ", t.scalar_type());
  ES_CHECK_VALUE(t.device() == ref.device(), name, ": expected the device of ", ref_name, " (",
                 device_name(ref.device()), "), got ", device_name(t.device()));
  if (same_shape) {
    ES_CHECK_VALUE(same_sizes(t, ref), name, ": expected the shape of ", ref_name, " ",
                   sizes_of(ref), ", got ", sizes_of(t));
  }
}

// Calls f(S{}) for the storage type S of a tensor of `dtype` (float, double, bf16, fp16;
// csrc/half.h), which check_float_tensor has admitted.
template <class Fn>
void with_storage(ScalarType dtype, Fn&& f) {
  switch (dtype) {
    case ScalarType::Float: f(float{}); break;
    case ScalarType::Double: f(double{}); break;
    case ScalarType::BFloat16: f(bf16{}); break;
    default: f(fp16{}); break;  // Half
  }
}
// A tensor's data as its storage type.
template <class S>
const S* in_ptr(const Tensor& t) {
  return static_cast<const S*>(t.data_ptr());
}
template <class S>
S* out_ptr(const Tensor& t) {
  return static_cast<S*>(t.data_ptr());
}

}  // namespace edgestereo
