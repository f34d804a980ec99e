// Plain C++ interface between the stable-ABI entry point (disparity_warp.cpp) and the
// per-path kernel files (csrc/simd/kernels_<isa>.cpp), which include no torch headers.
#pragma once

#include <cstdint>

#include "half.h"
#include "isa.h"

namespace edgestereo {
namespace disparity_warp {

// Contiguous tensors: features/out/grad_out/grad_features [B, C, H, W],
// disparity/mask/grad_disparity [B, 1, H, W].
struct Shape {
  int64_t B, C, H, W;
  bool border;  // padding_mode "border" (else "zeros")
};

template <class T>
struct Pointers {
  const T* features;   // backward: null unless grad_disparity is wanted
  const T* disparity;
  T* out;              // forward
  T* mask;             // forward; null unless asked for
  const T* grad_out;   // backward
  T* grad_features;    // backward; null when not needed
  T* grad_disparity;   // backward; null when not needed
};

// Work items are image rows (b, y): an item reads and writes only its own row of
// every tensor (a warp moves data along x only), so any partition over threads gives
// bitwise the same result. Each call gets `scratch` of scratch_bytes(...) bytes,
// 64-byte aligned, for the row's sampling plan and accumulators.
// Per storage type (float, double, bf16, fp16: csrc/half.h; the 16-bit types are
// computed in float and each result rounded once, see kernel_impl.h).
struct Kernels {
  // elem_size: bytes of one element of the storage type.
  int64_t (*scratch_bytes)(const Shape&, int64_t elem_size, bool backward);
  void (*forward_f32)(const Shape&, const Pointers<float>&, void* scratch, int64_t begin,
                      int64_t end);
  void (*forward_f64)(const Shape&, const Pointers<double>&, void* scratch, int64_t begin,
                      int64_t end);
  void (*forward_bf16)(const Shape&, const Pointers<bf16>&, void* scratch, int64_t begin,
                       int64_t end);
  void (*forward_f16)(const Shape&, const Pointers<fp16>&, void* scratch, int64_t begin,
                      int64_t end);
  void (*backward_f32)(const Shape&, const Pointers<float>&, void* scratch, int64_t begin,
                       int64_t end);
  void (*backward_f64)(const Shape&, const Pointers<double>&, void* scratch, int64_t begin,
                       int64_t end);
  void (*backward_bf16)(const Shape&, const Pointers<bf16>&, void* scratch, int64_t begin,
                        int64_t end);
  void (*backward_f16)(const Shape&, const Pointers<fp16>&, void* scratch, int64_t begin,
                       int64_t end);
};

ES_DECLARE_KERNEL_TABLES()

}  // namespace disparity_warp
}  // namespace edgestereo
