// Tuning of the smoothness kernels per SIMD path (included by kernel_impl.h inside
// the path's namespace). One entry for every path so far.
#pragma once

template <::edgestereo::Isa>
struct Tuning {
  // Columns per backward tile (a multiple of every vector length): the tile's flux
  // buffers (6 rows of it) stay in L1.
  static constexpr int64_t tile = 512;
};
