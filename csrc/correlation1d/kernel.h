// Plain C++ interface between the stable-ABI entry point (correlation1d.cpp) and the
// per-path kernel files (csrc/simd/kernels_<isa>.cpp). Kernel files include no torch headers:
// each is compiled for its own ISA, and inline torch code compiled for AVX-512 must
// never be linked into the portable path.
#pragma once

#include <cstdint>

#include "half.h"
#include "isa.h"

namespace edgestereo {
namespace correlation1d {

// Contiguous tensors: left/right [B, C, H, W], out/grad_out [B, G, D, H, W].
struct Shape {
  int64_t B, C, H, W;
  int64_t G;         // groups; each holds C / G channels
  int64_t min_disp;  // displacement i is min_disp + i * stride
  int64_t stride;
  int64_t D;         // number of displacements
};

template <class T>
struct Pointers {
  const T* left;
  const T* right;
  T* out;              // forward only
  const T* grad_out;   // backward only
  T* grad_left;        // backward; null when not needed
  T* grad_right;       // backward; null when not needed
};

// Work is split into independent items (no two items write the same element), so
// any partition over threads gives bitwise the same result.
struct Kernels {
  int64_t (*forward_items)(const Shape&, int64_t elem_size);
  int64_t (*backward_items)(const Shape&, int64_t elem_size);
  // Per storage type (csrc/half.h: bf16 / fp16 computed in float, each result rounded once).
  void (*forward_f32)(const Shape&, const Pointers<float>&, int64_t begin, int64_t end);
  void (*forward_f64)(const Shape&, const Pointers<double>&, int64_t begin, int64_t end);
  void (*forward_bf16)(const Shape&, const Pointers<bf16>&, int64_t begin, int64_t end);
  void (*forward_f16)(const Shape&, const Pointers<fp16>&, int64_t begin, int64_t end);
  void (*backward_f32)(const Shape&, const Pointers<float>&, int64_t begin, int64_t end);
  void (*backward_f64)(const Shape&, const Pointers<double>&, int64_t begin, int64_t end);
  void (*backward_bf16)(const Shape&, const Pointers<bf16>&, int64_t begin, int64_t end);
  void (*backward_f16)(const Shape&, const Pointers<fp16>&, int64_t begin, int64_t end);
};

ES_DECLARE_KERNEL_TABLES()

}  // namespace correlation1d
}  // namespace edgestereo
