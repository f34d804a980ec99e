// AVX-512 vector helpers for the kernel files compiled with
// `#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,...")`.
// Everything has internal linkage (anonymous namespace), so no inline function
// compiled for this ISA can be picked by the linker for another TU.
#pragma once

#include <immintrin.h>

#include <cstdint>

namespace edgestereo {
namespace simd {
namespace avx512 {
namespace {

// Register blocking of the correlation kernels (32 zmm registers).
struct Tiles {
  static constexpr int fwd_tt = 28;  // most diagonals per forward tile (accumulators)
  // Columns per channels-in-lanes backward tile, with 1 or 2 channel vectors
  // (X CV accumulators + X CV window registers).
  static constexpr int lanes_x1 = 15, lanes_x2 = 7;
  // Largest band (D) run without the diagonals (see correlation1d/kernel_impl.h).
  static constexpr int64_t narrow_fwd = 16;
};

inline __mmask16 lane_mask16(int lo, int hi) {
  return static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
}

// Orders the non-temporal stores before whatever the caller does next.
inline void stream_fence() { _mm_sfence(); }

template <class T>
struct Vec;

template <>
struct Vec<float> {
  using R = __m512;
  static constexpr int N = 16;
  static R zero() { return _mm512_setzero_ps(); }
  static R set1(float v) { return _mm512_set1_ps(v); }
  static R load(const float* p) { return _mm512_load_ps(p); }
  static R loadu(const float* p) { return _mm512_loadu_ps(p); }
  static void store(float* p, R v) { _mm512_store_ps(p, v); }
  static void storeu(float* p, R v) { _mm512_storeu_ps(p, v); }
  // Non-temporal store of a full, 64-byte aligned vector (write-once results).
  static void stream(float* p, R v) { _mm512_stream_ps(p, v); }
  static R fmadd(R a, R b, R c) { return _mm512_fmadd_ps(a, b, c); }
  static R add(R a, R b) { return _mm512_add_ps(a, b); }
  static R mul(R a, R b) { return _mm512_mul_ps(a, b); }
  // Lanes l in [lo, hi) get base[first + l], the others 0; reads base[first+lo, first+hi) only.
  static R load_part(const float* base, int64_t first, int lo, int hi) {
    return _mm512_maskz_expandloadu_ps(lane_mask16(lo, hi), base + first + lo);
  }
  // Writes base[first + l] for l in [lo, hi) only.
  static void store_part(float* base, int64_t first, R v, int lo, int hi) {
    _mm512_mask_storeu_ps(base + first, lane_mask16(lo, hi), v);
  }
  static R keep(R v, int lo, int hi) { return _mm512_maskz_mov_ps(lane_mask16(lo, hi), v); }
  static R bcast(const float* p) { return _mm512_set1_ps(*p); }
  // Gathers: lane l reads base[l * stride] (int32 offsets), lanes outside [lo, hi) are 0.
  using I = __m512i;
  static I index(int64_t stride) {
    return _mm512_mullo_epi32(_mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                              _mm512_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const float* base, I idx, int lo, int hi) {
    return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), lane_mask16(lo, hi), idx, base, 4);
  }
  // In-place 16 x 16 transpose: r[i] lane j -> r[j] lane i.
  static void transpose(R* r) {
    R t[16];
    for (int i = 0; i < 16; i += 2) {
      t[i] = _mm512_unpacklo_ps(r[i], r[i + 1]);
      t[i + 1] = _mm512_unpackhi_ps(r[i], r[i + 1]);
    }
    for (int i = 0; i < 16; i += 4) {
      const __m512d a = _mm512_castps_pd(t[i]), b = _mm512_castps_pd(t[i + 2]);
      const __m512d c = _mm512_castps_pd(t[i + 1]), d = _mm512_castps_pd(t[i + 3]);
      r[i] = _mm512_castpd_ps(_mm512_unpacklo_pd(a, b));
      r[i + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(a, b));
      r[i + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(c, d));
      r[i + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(c, d));
    }
    // r[4a + b], 128-bit block q: rows 4a..4a+3 at column 4q + b. Transpose the blocks.
    for (int b = 0; b < 4; ++b) {
      const R y0 = _mm512_shuffle_f32x4(r[b], r[4 + b], 0x44);
      const R y1 = _mm512_shuffle_f32x4(r[b], r[4 + b], 0xee);
      const R y2 = _mm512_shuffle_f32x4(r[8 + b], r[12 + b], 0x44);
      const R y3 = _mm512_shuffle_f32x4(r[8 + b], r[12 + b], 0xee);
      t[b] = _mm512_shuffle_f32x4(y0, y2, 0x88);
      t[4 + b] = _mm512_shuffle_f32x4(y0, y2, 0xdd);
      t[8 + b] = _mm512_shuffle_f32x4(y1, y3, 0x88);
      t[12 + b] = _mm512_shuffle_f32x4(y1, y3, 0xdd);
    }
    for (int i = 0; i < 16; ++i) r[i] = t[i];
  }
};

template <>
struct Vec<double> {
  using R = __m512d;
  static constexpr int N = 8;
  static R zero() { return _mm512_setzero_pd(); }
  static R set1(double v) { return _mm512_set1_pd(v); }
  static R load(const double* p) { return _mm512_load_pd(p); }
  static R loadu(const double* p) { return _mm512_loadu_pd(p); }
  static void store(double* p, R v) { _mm512_store_pd(p, v); }
  static void storeu(double* p, R v) { _mm512_storeu_pd(p, v); }
  static void stream(double* p, R v) { _mm512_stream_pd(p, v); }
  static R fmadd(R a, R b, R c) { return _mm512_fmadd_pd(a, b, c); }
  static R add(R a, R b) { return _mm512_add_pd(a, b); }
  static R mul(R a, R b) { return _mm512_mul_pd(a, b); }
  static R load_part(const double* base, int64_t first, int lo, int hi) {
    return _mm512_maskz_expandloadu_pd(static_cast<__mmask8>(lane_mask16(lo, hi)), base + first + lo);
  }
  static void store_part(double* base, int64_t first, R v, int lo, int hi) {
    _mm512_mask_storeu_pd(base + first, static_cast<__mmask8>(lane_mask16(lo, hi)), v);
  }
  static R keep(R v, int lo, int hi) {
    return _mm512_maskz_mov_pd(static_cast<__mmask8>(lane_mask16(lo, hi)), v);
  }
  static R bcast(const double* p) { return _mm512_set1_pd(*p); }
  using I = __m256i;
  static I index(int64_t stride) {
    return _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                              _mm256_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const double* base, I idx, int lo, int hi) {
    return _mm512_mask_i32gather_pd(_mm512_setzero_pd(), static_cast<__mmask8>(lane_mask16(lo, hi)),
                                    idx, base, 8);
  }
  static void transpose(R* r) {
    R t[8];
    for (int i = 0; i < 8; i += 2) {
      t[i] = _mm512_unpacklo_pd(r[i], r[i + 1]);
      t[i + 1] = _mm512_unpackhi_pd(r[i], r[i + 1]);
    }
    // t[2a + b], 128-bit block q: rows 2a, 2a+1 at column 2q + b. Transpose the 4x4 blocks.
    for (int b = 0; b < 2; ++b) {
      const R y0 = _mm512_shuffle_f64x2(t[b], t[2 + b], 0x44);
      const R y1 = _mm512_shuffle_f64x2(t[b], t[2 + b], 0xee);
      const R y2 = _mm512_shuffle_f64x2(t[4 + b], t[6 + b], 0x44);
      const R y3 = _mm512_shuffle_f64x2(t[4 + b], t[6 + b], 0xee);
      r[b] = _mm512_shuffle_f64x2(y0, y2, 0x88);
      r[2 + b] = _mm512_shuffle_f64x2(y0, y2, 0xdd);
      r[4 + b] = _mm512_shuffle_f64x2(y1, y3, 0x88);
      r[6 + b] = _mm512_shuffle_f64x2(y1, y3, 0xdd);
    }
  }
};

}  // namespace
}  // namespace avx512
}  // namespace simd
}  // namespace edgestereo
