// Tuning of the disparity-warp kernels per SIMD path (included by kernel_impl.h inside
// the path's namespace). A path without its own entry gets the generic one.
#pragma once

template <::edgestereo::Isa>
struct Tuning {
  // Window blocks of N outputs (two window loads and two-source permutes per block
  // and channel) where a block's taps fit; per-lane code elsewhere.
  static constexpr bool blocks = true;
  // The plan computed lane-parallel (plan_block) rather than per pixel.
  static constexpr bool vector_plan = false;
  // Channels per block visit (see kGroup), and how many blocks ahead each channel's
  // lines are prefetched (kAhead).
  static constexpr int64_t group = 4;
  static constexpr int64_t ahead = 4;
  // Outputs of at least this many bytes are written with streaming stores.
  static constexpr int64_t stream_bytes = int64_t(16) << 20;
  // Channel-vector rows (kernel_impl.h) for the rows with at least 1 / cv_share_* of
  // their blocks not fitting a window (0: every row): forward (16-bit storage: _half)
  // and backward.
  static constexpr bool channel_vectors = false;
  static constexpr int64_t cv_share_forward = 4;
  static constexpr int64_t cv_share_forward_half = 4;
  static constexpr int64_t cv_share_backward = 4;
};

// The baseline ISA has no variable permute: scalar rows, channel by channel.
template <>
struct Tuning<::edgestereo::Isa::portable> {
  static constexpr bool blocks = false;
  static constexpr bool vector_plan = false;
  static constexpr int64_t group = 1;
  static constexpr int64_t ahead = 0;
  static constexpr int64_t stream_bytes = int64_t(1) << 62;
  static constexpr bool channel_vectors = false;
  static constexpr int64_t cv_share_forward = 4;
  static constexpr int64_t cv_share_forward_half = 4;
  static constexpr int64_t cv_share_backward = 4;
};

// AVX2: a 32-byte vector is half a 64-byte line, so each block visit writes half a
// line of each of the group's channel rows. Streamed, those half lines leave
// partially filled write-combining buffers (flushed as partial writes): on Zen 3
// (AMD EPYC, family 25 model 1) the C32 544x960 forward ran 59.2 ms streamed against
// 9.4 ms with plain stores, constant disparity (issue 12's one-off build). Plain
// stores, which let the line be read for ownership and written back whole (again on
// Zen 3 with bench/kernel_timing.cpp: streaming made the forward 1.3-4x slower with
// groups of 1 or 2 channels too). The lane-parallel plan: the scalar plan_row and
// plan_tap_blocks took about a third of the forward's time (perf), and the C32
// 544x960 forward went from 0.55-0.57x to 0.44-0.47x the portable path's time
// (float32, constant and smooth disparities; bfloat16 0.39-0.41x -> 0.34-0.37x).
// Groups of 2 or 1 channels measured no better than 4.
// Channel-vector rows (bench/kernel_timing.cpp built with -DES_WARP_CV_KNOB, the
// designs in turns, C32 544x960, 2 threads, Zen 3; ms without -> with): backward
// 16.7-20.8 -> 15.4-18.4 (constant), 19.1-19.7 -> 15.2-15.6 (smooth), 25.7-26.2 ->
// 15.2-16.3 (rough) in every row; forward only in rough rows, where 9.0-9.6 ->
// 7.4-7.8 (in every row the constant and smooth forwards were 1.04-1.08x slower);
// bfloat16 in every row: forward 6.2-6.3 -> 5.7-6.0 (constant), 6.0-6.1 -> 5.5-5.6
// (smooth), 10.6 -> 5.4-5.6 (rough), backward 17.7-18.2 -> 14.6-15.2, 21.0-22.7 ->
// 16.0-16.3, 33.8-33.9 -> 15.5-15.8.
template <>
struct Tuning<::edgestereo::Isa::avx2> {
  static constexpr bool blocks = true;
  static constexpr bool vector_plan = true;
  static constexpr int64_t group = 4;
  static constexpr int64_t ahead = 4;
  static constexpr int64_t stream_bytes = int64_t(1) << 62;
  static constexpr bool channel_vectors = true;
  static constexpr int64_t cv_share_forward = 4;
  static constexpr int64_t cv_share_forward_half = 0;
  static constexpr int64_t cv_share_backward = 0;
};

// Measured on the Xeon (an earlier session): groups of 4 channels per block (their
// lines of one block share an L1 set when the channel stride is a multiple of 4 KB,
// so a group must stay well within the 12 ways), prefetch 4 blocks ahead, streaming
// stores from 16 MB, and the lane-parallel plan.
template <>
struct Tuning<::edgestereo::Isa::avx512> {
  static constexpr bool blocks = true;
  static constexpr bool vector_plan = true;
  static constexpr int64_t group = 4;
  static constexpr int64_t ahead = 4;
  static constexpr int64_t stream_bytes = int64_t(16) << 20;
  static constexpr bool channel_vectors = false;
  static constexpr int64_t cv_share_forward = 4;
  static constexpr int64_t cv_share_forward_half = 4;
  static constexpr int64_t cv_share_backward = 4;
};
