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
  // Backward tiles stepped along the copy rows (rows_tile: X columns by 1 or 2 channel
  // vectors, X CV accumulators + CV row registers + 1) instead of the displacements
  // (lanes_tile). Off where it was not measured.
  static constexpr bool bwd_by_row = false;
  static constexpr int rows_x1 = sv::kRegisters - 3, rows_x2 = (sv::kRegisters - 3) / 2;
  // Largest band (D) run without the diagonals (see narrow_band): every band, where
  // no gather instruction exists.
  static constexpr int64_t narrow_fwd = int64_t(1) << 30;
  // Channels ahead that the row copies prefetch (2-12 measured on the Xeon, 2 best).
  static constexpr int64_t stage_prefetch = 2;
  // Store policy (see stream_forward): outputs of at least stream_bytes, the forward
  // volume when it has at least stream_fwd_min_planes planes, the gradients if
  // stream_bwd. (Before the policy existed every path streamed every whole aligned
  // vector: kept where nothing else was measured.)
  static constexpr int64_t stream_bytes = 0;
  static constexpr int64_t stream_fwd_min_planes = 1;
  static constexpr bool stream_bwd = true;
};

template <>
struct Tuning<::edgestereo::Isa::avx2> {
  static constexpr int fwd_tt = 12;
  static constexpr int lanes_x1 = 7, lanes_x2 = 3;
  static constexpr bool bwd_by_row = true;
  static constexpr int rows_x1 = 12, rows_x2 = 6;
  static constexpr int64_t narrow_fwd = 8;
  static constexpr int64_t stage_prefetch = 2;
  // Store policy on Zen 3 (AMD EPYC, family 25 model 1). A 32-byte vector is half a
  // line; each x vector of the forward writes half a line of each of the D planes,
  // each backward block half a line of each of cg channel rows. Streamed half lines
  // cost a partial write-combining flush each unless the other half follows soon:
  // issue 12's one-off build measured the residual forward (D = 21) 45.4 ms streamed
  // against 33.2 ms plain, but the main forward (D = 97, 128 channels: long tiles
  // between the halves; a 51 MB volume against a 32 MB L3) 57.9 ms streamed
  // against 66.3 ms plain. So: the forward volume streamed from 64 planes, the
  // gradients plainly stored (measured per path by `python -m edgestereo_ops.bench --only paths`;
  // the README's per-path table).
  static constexpr int64_t stream_bytes = int64_t(16) << 20;
  static constexpr int64_t stream_fwd_min_planes = 64;
  static constexpr bool stream_bwd = false;
};

template <>
struct Tuning<::edgestereo::Isa::avx512> {
  static constexpr int fwd_tt = 28;
  static constexpr int lanes_x1 = 15, lanes_x2 = 7;
  static constexpr bool bwd_by_row = false;  // (not measured on an AVX-512 CPU)
  static constexpr int rows_x1 = 28, rows_x2 = 14;
  static constexpr int64_t narrow_fwd = 16;  // measured on the Xeon at the main and residual sizes
  static constexpr int64_t stage_prefetch = 2;
  // Streaming stores everywhere, as on the Xeon before the policy existed (a 64-byte
  // vector is one whole line per visit).
  static constexpr int64_t stream_bytes = 0;
  static constexpr int64_t stream_fwd_min_planes = 1;
  static constexpr bool stream_bwd = true;
};
