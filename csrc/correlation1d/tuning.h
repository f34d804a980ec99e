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
  // (lanes_tile), for groups of one / two channel vectors. Off where not measured.
  static constexpr bool bwd_by_row_x1 = false, bwd_by_row_x2 = false;
  static constexpr int rows_x1 = sv::kRegisters - 3, rows_x2 = (sv::kRegisters - 3) / 2;
  // Largest band (D) run without the diagonals (see narrow_band): every band, where
  // no gather instruction exists.
  static constexpr int64_t narrow_fwd = int64_t(1) << 30;
  // Direct bands in line tiles (fwd_line_tile: fwd_line_acc accumulators over the
  // vectors of one output line, stored from the registers) instead of fwd_tile's
  // columns stored through SB. Off where not measured.
  static constexpr bool fwd_lines = false;
  static constexpr int fwd_line_acc = sv::kRegisters - 2;
  // The backward with x in the lanes (backward_lines: bwd_line_acc accumulators over
  // the vectors of one gradient line) instead of the channels (backward_lanes), for
  // groups of more than one channel vector and bands of up to bwd_lines_max_d
  // displacements. Off (0) where not measured.
  static constexpr int64_t bwd_lines_max_d = 0;
  static constexpr int bwd_line_acc = sv::kRegisters - 2;
  // backward_lanes prefetches the next item's gradient rows when they take at most
  // this many bytes (0: never; not measured).
  static constexpr int64_t bwd_prefetch_next_bytes = 0;
  // Channels ahead that the row copies prefetch (2-12 measured on the Xeon, 2 best).
  static constexpr int64_t stage_prefetch = 2;
  // Store policy (see stream_forward): outputs of at least stream_bytes, the forward
  // volume when it has at least stream_fwd_min_planes planes, the gradients if
  // stream_bwd. (Before the policy existed every path streamed every whole aligned
  // vector: kept where nothing else was measured.)
  static constexpr int64_t stream_bytes = 0;
  static constexpr int64_t stream_fwd_min_planes = 1;
  static constexpr bool stream_fwd_lines = true;  // (the line tiles' volume, if fwd_lines)
  static constexpr int64_t fwd_line_vectors_max = 64;  // (a whole line)
  static constexpr bool stream_bwd = true;
  static constexpr bool stream_bwd_lines = true;  // (backward_lines' gradients, if stream_bwd)
};

template <>
struct Tuning<::edgestereo::Isa::avx2> {
  // Measured on Zen 3 (AMD EPYC, family 25 model 1) with bench/correlation_timing.cpp
  // (float32, 1 thread, the best of 3 interleaved runs of 7 per build; the machine
  // was shared with a process outside the CPU lock, so differences under ~10 % are
  // noise). Not measured on an Intel AVX2 CPU.
  static constexpr int fwd_tt = 12;
  static constexpr int lanes_x1 = 7, lanes_x2 = 3;
  // The rows tile at 2 channel vectors (residual size, 32 channels: 6 x 2
  // accumulators against the window tile's latency-bound 3 x 2): the whole backward
  // 68 ms against 72 ms. At 1 vector (group-wise, 8 channels a group, D = 48: 11
  // extra steps of 59) 30 ms against 26 ms, so that one keeps the window tile.
  static constexpr bool bwd_by_row_x1 = false, bwd_by_row_x2 = true;
  static constexpr int rows_x1 = 12, rows_x2 = 6;
  // Bands up to 48 run direct (unaligned loads, no gathers: vgatherdps is a slow
  // multi-uop sequence on Zen): group-wise (D = 48) forward 22.0 ms against 23.1 ms
  // with the diagonals, the residual (D = 21) 43.2 against 46.9 (the old crossover,
  // 8, was measured on the Xeon).
  static constexpr int64_t narrow_fwd = 48;
  // (measurement: see the commit adding it)
  static constexpr bool fwd_lines = true;
  static constexpr int fwd_line_acc = 14;
  static constexpr int64_t bwd_lines_max_d = 48;
  static constexpr int bwd_line_acc = 14;
  static constexpr int64_t bwd_prefetch_next_bytes = int64_t(64) << 10;
  static constexpr int64_t stage_prefetch = 2;
  // Store policy. A 32-byte vector is half a 64-byte line, and a streamed half line
  // costs a partial write-combining flush unless the other half follows at once:
  // issue 12's one-off build, storing one x vector at a time, measured the residual
  // forward 45.4 ms streamed against 33.2 ms plain. The kernels now write whole lines
  // (the forward's x vectors in line groups, the backward's blocks 2N columns wide),
  // and streaming pays everywhere it was measured: main forward 79.7 against 80.9 ms
  // (64-plane threshold), residual 46.9 against 69.3, group-wise 23.1 against 26.6;
  // the residual backward 72 against 87 ms plain.
  static constexpr int64_t stream_bytes = int64_t(16) << 20;
  static constexpr int64_t stream_fwd_min_planes = 1;
  // The line tiles' volume (bands up to narrow_fwd) is stored plain: since they go
  // over the line tiles displacement-tile major (each tile's TT planes written along
  // the whole row before the next TT), plain stores beat streamed ones at every size
  // measured: group-wise fwd 8.0-8.2 -> 6.5-6.8 ms, residual 16.1-17.8 -> 15.4-16.0,
  // 16 channels a group (GwcNet's shape, 20 groups) 5.0-5.9 -> 4.7-5.2
  // (bench/correlation_timing.cpp, 5 interleaved rounds; the commit adding it).
  static constexpr bool stream_fwd_lines = false;
  // Line tiles of 2 vectors for the 16-bit types too (half a line: 16-byte stores,
  // fine stored plain), TT = 7 as float's instead of 4 vectors by TT = 3 (16 loads per
  // 12 FMAs against 16 per 14).
  static constexpr int64_t fwd_line_vectors_max = 2;
  static constexpr bool stream_bwd = true;
  // backward_lines' gradients (bands up to bwd_lines_max_d) are stored plain, a
  // channel block's rows written along the whole row before the next block's:
  // residual bwd f32 33.4/33.1/32.6/36.2/32.7/38.6 -> 29.2/29.1/32.4/31.9/34.2/31.0 ms,
  // bf16 33.3/33.7/33.5/35.7 -> 26.0/26.0/25.7/29.9. backward_lanes keeps streaming
  // (plain: main bf16 bwd 68-70 -> 78-80 ms).
  static constexpr bool stream_bwd_lines = false;
};

template <>
struct Tuning<::edgestereo::Isa::avx512> {
  static constexpr int fwd_tt = 28;
  static constexpr int lanes_x1 = 15, lanes_x2 = 7;
  static constexpr bool bwd_by_row_x1 = false, bwd_by_row_x2 = false;  // (no AVX-512 CPU measured)
  static constexpr int rows_x1 = 28, rows_x2 = 14;
  static constexpr int64_t narrow_fwd = 16;  // measured on the Xeon at the main and residual sizes
  static constexpr bool fwd_lines = false;     // (not measured on an AVX-512 CPU)
  static constexpr int fwd_line_acc = 28;
  static constexpr int64_t bwd_lines_max_d = 0;  // (not measured on an AVX-512 CPU)
  static constexpr int bwd_line_acc = 28;
  static constexpr int64_t bwd_prefetch_next_bytes = 0;
  static constexpr int64_t stage_prefetch = 2;
  // Streaming stores everywhere, as on the Xeon before the policy existed (a 64-byte
  // vector is one whole line per visit).
  static constexpr int64_t stream_bytes = 0;
  static constexpr int64_t stream_fwd_min_planes = 1;
  static constexpr bool stream_fwd_lines = true;  // (the line tiles' volume, if fwd_lines)
  static constexpr int64_t fwd_line_vectors_max = 64;  // (a whole line)
  static constexpr bool stream_bwd = true;
  static constexpr bool stream_bwd_lines = true;  // (backward_lines' gradients, if stream_bwd)
};
