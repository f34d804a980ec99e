// Input checks shared by every op's CPU entry point. The Python wrappers run the
// same checks first (edgestereo_ops/_checks.py); these guard direct calls of the
// dispatcher ops (torch.ops.edgestereo_ops.*). Each message names the argument.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/util/Exception.h>

namespace edgestereo {

inline void check_float_tensor(const at::Tensor& t, const char* name, int64_t ndim,
                               const char* layout) {
  TORCH_CHECK_VALUE(t.dim() == ndim, name, ": expected a ", ndim, "-D tensor ", layout,
                    ", got shape ", t.sizes());
  TORCH_CHECK_TYPE(t.scalar_type() == at::kFloat || t.scalar_type() == at::kDouble, name,
                   ": expected dtype float32 or float64, got ", t.scalar_type());
  TORCH_CHECK_VALUE(t.device().is_cpu(), name, ": expected a CPU tensor, got device ",
                    t.device());
}

inline void check_like(const at::Tensor& ref, const char* ref_name, const at::Tensor& t,
                       const char* name, bool same_shape = true) {
  TORCH_CHECK_TYPE(t.scalar_type() == ref.scalar_type(), name, ": expected the dtype of ",
                   ref_name, " (", ref.scalar_type(), "), got ", t.scalar_type());
  TORCH_CHECK_VALUE(t.device() == ref.device(), name, ": expected the device of ", ref_name,
                    " (", ref.device(), "), got ", t.device());
  if (same_shape) {
    TORCH_CHECK_VALUE(t.sizes() == ref.sizes(), name, ": expected the shape of ", ref_name, " ",
                      ref.sizes(), ", got ", t.sizes());
  }
}

}  // namespace edgestereo
