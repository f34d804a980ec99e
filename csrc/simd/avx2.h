// AVX2 + FMA vector helpers for the kernel files compiled with
// `#pragma GCC target("avx2,fma,...")`. Internal linkage, as in avx512.h.
#pragma once

#include <immintrin.h>

#include <cstdint>

namespace edgestereo {
namespace simd {
namespace avx2 {
namespace {

// Register blocking of the correlation kernels (16 ymm registers: 12 accumulators).
struct Tiles {
  static constexpr int fwd_tt = 12;
  // Columns per channels-in-lanes backward tile, with 1 or 2 channel vectors
  // (X CV accumulators + X CV window registers).
  static constexpr int lanes_x1 = 7, lanes_x2 = 3;
  // Largest band (D) run without the diagonals (see correlation1d/kernel_impl.h).
  static constexpr int64_t narrow_fwd = 8;
};

inline void stream_fence() { _mm_sfence(); }

// All-ones in the 32-bit lanes l in [lo, hi) of 8.
inline __m256i lane_mask8(int lo, int hi) {
  const __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_and_si256(_mm256_cmpgt_epi32(idx, _mm256_set1_epi32(lo - 1)),
                          _mm256_cmpgt_epi32(_mm256_set1_epi32(hi), idx));
}
// All-ones in the 64-bit lanes l in [lo, hi) of 4.
inline __m256i lane_mask4(int lo, int hi) {
  const __m256i idx = _mm256_setr_epi64x(0, 1, 2, 3);
  return _mm256_and_si256(_mm256_cmpgt_epi64(idx, _mm256_set1_epi64x(lo - 1)),
                          _mm256_cmpgt_epi64(_mm256_set1_epi64x(hi), idx));
}

template <class T>
struct Vec;

template <>
struct Vec<float> {
  using R = __m256;
  static constexpr int N = 8;
  static R zero() { return _mm256_setzero_ps(); }
  static R set1(float v) { return _mm256_set1_ps(v); }
  static R load(const float* p) { return _mm256_load_ps(p); }
  static R loadu(const float* p) { return _mm256_loadu_ps(p); }
  static void store(float* p, R v) { _mm256_store_ps(p, v); }
  static void storeu(float* p, R v) { _mm256_storeu_ps(p, v); }
  // Non-temporal store of a full vector; p must be aligned to the vector size.
  static void stream(float* p, R v) { _mm256_stream_ps(p, v); }
  static R fmadd(R a, R b, R c) { return _mm256_fmadd_ps(a, b, c); }
  static R add(R a, R b) { return _mm256_add_ps(a, b); }
  static R mul(R a, R b) { return _mm256_mul_ps(a, b); }
  // Lanes l in [lo, hi) get base[first + l], the others 0; reads base[first+lo, first+hi) only.
  static R load_part(const float* base, int64_t first, int lo, int hi) {
    alignas(32) float t[N] = {};
    for (int l = lo; l < hi; ++l) t[l] = base[first + l];
    return _mm256_load_ps(t);
  }
  static void store_part(float* base, int64_t first, R v, int lo, int hi) {
    alignas(32) float t[N];
    _mm256_store_ps(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  static R keep(R v, int lo, int hi) { return _mm256_and_ps(v, _mm256_castsi256_ps(lane_mask8(lo, hi))); }
  static R bcast(const float* p) { return _mm256_broadcast_ss(p); }
  using I = __m256i;
  static I index(int64_t stride) {
    return _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                              _mm256_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const float* base, I idx, int lo, int hi) {
    return _mm256_mask_i32gather_ps(_mm256_setzero_ps(), base, idx,
                                    _mm256_castsi256_ps(lane_mask8(lo, hi)), 4);
  }
  static void transpose(R* r) {
    R t[8], u[8];
    for (int i = 0; i < 8; i += 2) {
      t[i] = _mm256_unpacklo_ps(r[i], r[i + 1]);
      t[i + 1] = _mm256_unpackhi_ps(r[i], r[i + 1]);
    }
    for (int i = 0; i < 8; i += 4) {
      u[i] = _mm256_shuffle_ps(t[i], t[i + 2], 0x44);
      u[i + 1] = _mm256_shuffle_ps(t[i], t[i + 2], 0xee);
      u[i + 2] = _mm256_shuffle_ps(t[i + 1], t[i + 3], 0x44);
      u[i + 3] = _mm256_shuffle_ps(t[i + 1], t[i + 3], 0xee);
    }
    // u[4a + b], 128-bit half h: rows 4a..4a+3 at column 4h + b.
    for (int b = 0; b < 4; ++b) {
      r[b] = _mm256_permute2f128_ps(u[b], u[4 + b], 0x20);
      r[4 + b] = _mm256_permute2f128_ps(u[b], u[4 + b], 0x31);
    }
  }
};

template <>
struct Vec<double> {
  using R = __m256d;
  static constexpr int N = 4;
  static R zero() { return _mm256_setzero_pd(); }
  static R set1(double v) { return _mm256_set1_pd(v); }
  static R load(const double* p) { return _mm256_load_pd(p); }
  static R loadu(const double* p) { return _mm256_loadu_pd(p); }
  static void store(double* p, R v) { _mm256_store_pd(p, v); }
  static void storeu(double* p, R v) { _mm256_storeu_pd(p, v); }
  static void stream(double* p, R v) { _mm256_stream_pd(p, v); }
  static R fmadd(R a, R b, R c) { return _mm256_fmadd_pd(a, b, c); }
  static R add(R a, R b) { return _mm256_add_pd(a, b); }
  static R mul(R a, R b) { return _mm256_mul_pd(a, b); }
  static R load_part(const double* base, int64_t first, int lo, int hi) {
    alignas(32) double t[N] = {};
    for (int l = lo; l < hi; ++l) t[l] = base[first + l];
    return _mm256_load_pd(t);
  }
  static void store_part(double* base, int64_t first, R v, int lo, int hi) {
    alignas(32) double t[N];
    _mm256_store_pd(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  static R keep(R v, int lo, int hi) { return _mm256_and_pd(v, _mm256_castsi256_pd(lane_mask4(lo, hi))); }
  static R bcast(const double* p) { return _mm256_broadcast_sd(p); }
  using I = __m128i;
  static I index(int64_t stride) {
    return _mm_mullo_epi32(_mm_setr_epi32(0, 1, 2, 3), _mm_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const double* base, I idx, int lo, int hi) {
    return _mm256_mask_i32gather_pd(_mm256_setzero_pd(), base, idx,
                                    _mm256_castsi256_pd(lane_mask4(lo, hi)), 8);
  }
  static void transpose(R* r) {
    const R t0 = _mm256_unpacklo_pd(r[0], r[1]), t1 = _mm256_unpackhi_pd(r[0], r[1]);
    const R t2 = _mm256_unpacklo_pd(r[2], r[3]), t3 = _mm256_unpackhi_pd(r[2], r[3]);
    r[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
    r[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
    r[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
    r[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
  }
};

}  // namespace
}  // namespace avx2
}  // namespace simd
}  // namespace edgestereo
