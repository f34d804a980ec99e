// Tuning of the correlation kernels per SIMD path (included by kernel_impl.h inside
// the path's namespace). A path without its own entry gets the generic one, derived
// from its backend's register count.
#pragma once

template <::edgestereo::Isa>
struct Tuning {
  // Register blocking: forward accumulators (diagonals) per tile, and columns per
  // channels-in-lanes backward tile with 1 or 2 channel vectors (X CV accumulators +
  // X CV window registers).
  static constexpr int fwd_tt = sv::kRegisters - 4;
  static constexpr int lanes_x1 = sv::kRegisters / 2 - 1, lanes_x2 = sv::kRegisters / 4 - 1;
  // Largest band (D) run without the diagonals (see narrow_band): every band, where
  // no gather instruction exists.
  static constexpr int64_t narrow_fwd = int64_t(1) << 30;
  // Channels ahead that the row copies prefetch (2-12 measured on the Xeon, 2 best).
  static constexpr int64_t stage_prefetch = 2;
};

template <>
struct Tuning<::edgestereo::Isa::avx2> {
  static constexpr int fwd_tt = 12;
  static constexpr int lanes_x1 = 7, lanes_x2 = 3;
  static constexpr int64_t narrow_fwd = 8;
  static constexpr int64_t stage_prefetch = 2;
};

template <>
struct Tuning<::edgestereo::Isa::avx512> {
  static constexpr int fwd_tt = 28;
  static constexpr int lanes_x1 = 15, lanes_x2 = 7;
  static constexpr int64_t narrow_fwd = 16;  // measured on the Xeon at the main and residual sizes
  static constexpr int64_t stage_prefetch = 2;
};
