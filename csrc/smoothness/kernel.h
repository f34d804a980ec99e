// Plain C++ interface between the stable-ABI entry point (smoothness.cpp) and the
// per-path kernel files (csrc/simd/kernels_<isa>.cpp), which include no torch headers (see
// csrc/correlation1d/kernel.h for why).
#pragma once

#include <cstdint>

#include "half.h"
#include "isa.h"

namespace edgestereo {
namespace smoothness {

// Contiguous [B, 1, H, W] tensors seen as R = B * H rows of W pixels; row r is row
// y = r % H of image r / H. A y-term links row r to row r + 1 only when y < H - 1.
struct Shape {
  int64_t B, H, W;
};

// Work items are fixed blocks of `rows_per_item` consecutive rows (the last one may
// be shorter). Their size depends on the shape only, never on the thread count, so
// the per-item partial sums, added in item order, give bitwise the same loss
// whatever the partition over threads.
int64_t forward_rows_per_item(const Shape& s);
int64_t backward_rows_per_item(const Shape& s);
constexpr int64_t kMaxForwardItems = 1024;  // forward_rows_per_item keeps items <= this

// S: the tensors' storage type (float, double, bf16, fp16); scalars are in the compute
// type compute_t<S> (float for the 16-bit types: each stored result is the float
// computation's, rounded once).
template <class S>
struct ForwardArgs {
  const S* d;            // disparity
  const S* e;            // edge map
  const uint8_t* valid;  // mask (nonzero = valid pixel), or null
  compute_t<S> neg_beta;  // -beta
  int64_t rows_per_item;
  S* out;                // reduction 'none': per-pixel loss [B, 1, H, W]; else null
  double* partial;       // else: one sum per item
  int64_t* count;        // with a mask and reduction 'mean': valid pixels per item
};

template <class S>
struct BackwardArgs {
  const S* d;
  const S* e;
  const uint8_t* valid;  // or null
  compute_t<S> neg_beta;
  int64_t rows_per_item;
  const S* grad_out;     // reduction 'none': [B, 1, H, W]; else null and `scale` is used
  compute_t<S> scale;    // d loss / d term for 'mean' / 'sum'
  S* grad_d;             // null when not needed
  S* grad_e;             // null when not needed
};

struct Kernels {
  // Items [begin, end): rows [begin * rows_per_item, min(end * rows_per_item, B * H)).
  void (*forward_f32)(const Shape&, const ForwardArgs<float>&, int64_t begin, int64_t end);
  void (*forward_f64)(const Shape&, const ForwardArgs<double>&, int64_t begin, int64_t end);
  void (*forward_bf16)(const Shape&, const ForwardArgs<bf16>&, int64_t begin, int64_t end);
  void (*forward_f16)(const Shape&, const ForwardArgs<fp16>&, int64_t begin, int64_t end);
  void (*backward_f32)(const Shape&, const BackwardArgs<float>&, int64_t begin, int64_t end);
  void (*backward_f64)(const Shape&, const BackwardArgs<double>&, int64_t begin, int64_t end);
  void (*backward_bf16)(const Shape&, const BackwardArgs<bf16>&, int64_t begin, int64_t end);
  void (*backward_f16)(const Shape&, const BackwardArgs<fp16>&, int64_t begin, int64_t end);
  // Nonzero bytes of valid[0, n): N of a masked 'mean' in the backward.
  int64_t (*count_valid)(const uint8_t* valid, int64_t n);
};

ES_DECLARE_KERNEL_TABLES()

}  // namespace smoothness
}  // namespace edgestereo
