// The avx512 backend: 64-byte vectors, AVX-512 F/BW/DQ/VL (32 zmm registers, mask
// registers). Included by simd.h only, after `#pragma GCC target("avx512f,...")`.
//
// Tuned on an Intel Xeon (the development machine of an earlier session); it cannot
// run on the AMD EPYC (Zen 3) where the avx2 backend was tuned. It relies on mask
// registers for every partial access (masked loads and stores, expand-loads, zeroing
// moves), vpermt2ps/pd for the two-source permutes, vgatherdps/pd for gathers from
// L1-resident buffers, vscalefps/pd in exp, and 64-byte streaming stores (a whole
// cache line each).
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

constexpr int kBytes = 64;
constexpr int kRegisters = 32;

inline void stream_fence() { _mm_sfence(); }

inline int64_t count_nonzero(const uint8_t* p, int64_t n) {
  int64_t c = 0, i = 0;
  for (; i + 64 <= n; i += 64) {
    const __m512i b = _mm512_loadu_si512(p + i);
    c += __builtin_popcountll(_mm512_test_epi8_mask(b, b));
  }
  for (; i < n; ++i) c += p[i] != 0;
  return c;
}

inline __mmask16 lane_mask16(int lo, int hi) {
  return static_cast<__mmask16>(((1u << hi) - 1u) & ~((1u << lo) - 1u));
}

template <class T>
struct Vec;

template <>
struct Vec<float> {
  using T = float;
  using R = __m512;
  using M = __mmask16;
  using GI = __m512i;
  using PI = __m512i;
  static constexpr int N = 16;

  static R zero() { return _mm512_setzero_ps(); }
  static R set1(T v) { return _mm512_set1_ps(v); }
  static R iota() { return _mm512_setr_ps(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15); }

  static R load(const T* p) { return _mm512_load_ps(p); }
  static R loadu(const T* p) { return _mm512_loadu_ps(p); }
  static R load_n(const T* p, int64_t n) { return _mm512_maskz_loadu_ps(lanes(n), p); }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    return _mm512_maskz_expandloadu_ps(lane_mask16(lo, hi), base + first + lo);
  }
  static void store(T* p, R v) { _mm512_store_ps(p, v); }
  static void storeu(T* p, R v) { _mm512_storeu_ps(p, v); }
  static void store_n(T* p, R v, int64_t n) { _mm512_mask_storeu_ps(p, lanes(n), v); }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    _mm512_mask_storeu_ps(base + first, lane_mask16(lo, hi), v);
  }
  // Non-temporal store of a whole, 64-byte aligned vector (write-once results).
  static void stream(T* p, R v) { _mm512_stream_ps(p, v); }
  static R bcast(const T* p) { return _mm512_set1_ps(*p); }

  static R add(R a, R b) { return _mm512_add_ps(a, b); }
  static R sub(R a, R b) { return _mm512_sub_ps(a, b); }
  static R mul(R a, R b) { return _mm512_mul_ps(a, b); }
  static R fmadd(R a, R b, R c) { return _mm512_fmadd_ps(a, b, c); }
  static R min(R a, R b) { return _mm512_min_ps(a, b); }
  static R max(R a, R b) { return _mm512_max_ps(a, b); }
  static R abs(R a) { return _mm512_abs_ps(a); }
  static R floor(R a) { return _mm512_roundscale_ps(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
  static R round(R a) { return _mm512_roundscale_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static R sgn(R a) {
    return _mm512_mask_mov_ps(_mm512_maskz_mov_ps(gt(a, zero()), set1(1.0f)), lt(a, zero()), set1(-1.0f));
  }
  // p * 2^n for integral n; scalef rounds denormal results and overflows to inf.
  static R ldexp(R p, R n) { return _mm512_scalef_ps(p, n); }

  static M lanes(int64_t n) { return n >= N ? M(0xFFFF) : M((1u << n) - 1u); }
  static M bits(uint32_t m) { return M(m); }
  static M lt(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_LT_OQ); }
  static M le(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_LE_OQ); }
  static M gt(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_GT_OQ); }
  static M ge(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_GE_OQ); }
  static M eq(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_EQ_OQ); }
  static M ne(R a, R b) { return _mm512_cmp_ps_mask(a, b, _CMP_NEQ_UQ); }
  static M both(M a, M b) { return M(a & b); }
  static M either(M a, M b) { return M(a | b); }
  static bool any(M m) { return m != 0; }
  static int64_t count(M m) { return __builtin_popcount(m); }
  static M valid(const uint8_t* m, int64_t n) {
    const __m128i b = _mm_maskz_loadu_epi8(lanes(n), m);
    return _mm_test_epi8_mask(b, b);
  }
  static R select(M m, R v) { return _mm512_maskz_mov_ps(m, v); }
  static R select(M m, R a, R b) { return _mm512_mask_mov_ps(b, m, a); }
  static R keep(R v, int lo, int hi) { return _mm512_maskz_mov_ps(lane_mask16(lo, hi), v); }

  static T reduce_min(M m, R v) { return _mm512_mask_reduce_min_ps(m, v); }
  static T reduce_max(M m, R v) { return _mm512_mask_reduce_max_ps(m, v); }
  struct Acc {
    __m512d lo, hi;
  };
  static Acc acc_zero() { return {_mm512_setzero_pd(), _mm512_setzero_pd()}; }
  static void acc_add(Acc& a, R v) {
    a.lo = _mm512_add_pd(a.lo, _mm512_cvtps_pd(_mm512_castps512_ps256(v)));
    a.hi = _mm512_add_pd(a.hi, _mm512_cvtps_pd(_mm512_extractf32x8_ps(v, 1)));
  }
  static double acc_sum(const Acc& a) {
    alignas(64) double l[16];
    _mm512_store_pd(l, a.lo);
    _mm512_store_pd(l + 8, a.hi);
    double s = 0;
    for (int i = 0; i < 16; ++i) s += l[i];
    return s;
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

  // Gathers: lane l reads base[l * stride] (int32 offsets), lanes outside [lo, hi) are 0.
  static GI index(int64_t stride) {
    return _mm512_mullo_epi32(_mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                              _mm512_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const T* base, GI idx, int lo, int hi) {
    return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), lane_mask16(lo, hi), idx, base, 4);
  }

  static PI perm_index(const int* rel) { return _mm512_loadu_si512(rel); }
  static PI perm_index(const uint8_t* rel) {
    return _mm512_cvtepu8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(rel)));
  }
  static PI perm_index(R rel) { return _mm512_cvttps_epi32(rel); }
  static R perm2(R lo, PI i, R hi) { return _mm512_permutex2var_ps(lo, i, hi); }
  static R perm2z(M m, R lo, PI i, R hi) { return _mm512_maskz_permutex2var_ps(m, lo, i, hi); }

  static void store_index(int64_t* p, R v) {
    const __m512i i = _mm512_cvttps_epi32(v);
    _mm512_storeu_si512(p, _mm512_cvtepi32_epi64(_mm512_castsi512_si256(i)));
    _mm512_storeu_si512(p + 8, _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64(i, 1)));
  }
};

template <>
struct Vec<double> {
  using T = double;
  using R = __m512d;
  using M = __mmask8;
  using GI = __m256i;
  using PI = __m512i;
  static constexpr int N = 8;

  static R zero() { return _mm512_setzero_pd(); }
  static R set1(T v) { return _mm512_set1_pd(v); }
  static R iota() { return _mm512_setr_pd(0, 1, 2, 3, 4, 5, 6, 7); }

  static R load(const T* p) { return _mm512_load_pd(p); }
  static R loadu(const T* p) { return _mm512_loadu_pd(p); }
  static R load_n(const T* p, int64_t n) { return _mm512_maskz_loadu_pd(lanes(n), p); }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    return _mm512_maskz_expandloadu_pd(static_cast<__mmask8>(lane_mask16(lo, hi)), base + first + lo);
  }
  static void store(T* p, R v) { _mm512_store_pd(p, v); }
  static void storeu(T* p, R v) { _mm512_storeu_pd(p, v); }
  static void store_n(T* p, R v, int64_t n) { _mm512_mask_storeu_pd(p, lanes(n), v); }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    _mm512_mask_storeu_pd(base + first, static_cast<__mmask8>(lane_mask16(lo, hi)), v);
  }
  static void stream(T* p, R v) { _mm512_stream_pd(p, v); }
  static R bcast(const T* p) { return _mm512_set1_pd(*p); }

  static R add(R a, R b) { return _mm512_add_pd(a, b); }
  static R sub(R a, R b) { return _mm512_sub_pd(a, b); }
  static R mul(R a, R b) { return _mm512_mul_pd(a, b); }
  static R fmadd(R a, R b, R c) { return _mm512_fmadd_pd(a, b, c); }
  static R min(R a, R b) { return _mm512_min_pd(a, b); }
  static R max(R a, R b) { return _mm512_max_pd(a, b); }
  static R abs(R a) { return _mm512_abs_pd(a); }
  static R floor(R a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
  static R round(R a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static R sgn(R a) {
    return _mm512_mask_mov_pd(_mm512_maskz_mov_pd(gt(a, zero()), set1(1.0)), lt(a, zero()), set1(-1.0));
  }
  static R ldexp(R p, R n) { return _mm512_scalef_pd(p, n); }

  static M lanes(int64_t n) { return n >= N ? M(0xFF) : M((1u << n) - 1u); }
  static M bits(uint32_t m) { return M(m); }
  static M lt(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
  static M le(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_LE_OQ); }
  static M gt(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ); }
  static M ge(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_GE_OQ); }
  static M eq(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_EQ_OQ); }
  static M ne(R a, R b) { return _mm512_cmp_pd_mask(a, b, _CMP_NEQ_UQ); }
  static M both(M a, M b) { return M(a & b); }
  static M either(M a, M b) { return M(a | b); }
  static bool any(M m) { return m != 0; }
  static int64_t count(M m) { return __builtin_popcount(m); }
  static M valid(const uint8_t* m, int64_t n) {
    const __m128i b = _mm_maskz_loadu_epi8(__mmask16(lanes(n)), m);
    return M(_mm_test_epi8_mask(b, b));
  }
  static R select(M m, R v) { return _mm512_maskz_mov_pd(m, v); }
  static R select(M m, R a, R b) { return _mm512_mask_mov_pd(b, m, a); }
  static R keep(R v, int lo, int hi) {
    return _mm512_maskz_mov_pd(static_cast<__mmask8>(lane_mask16(lo, hi)), v);
  }

  static T reduce_min(M m, R v) { return _mm512_mask_reduce_min_pd(m, v); }
  static T reduce_max(M m, R v) { return _mm512_mask_reduce_max_pd(m, v); }
  struct Acc {
    __m512d a;
  };
  static Acc acc_zero() { return {_mm512_setzero_pd()}; }
  static void acc_add(Acc& a, R v) { a.a = _mm512_add_pd(a.a, v); }
  static double acc_sum(const Acc& a) {
    alignas(64) double l[8];
    _mm512_store_pd(l, a.a);
    double s = 0;
    for (int i = 0; i < 8; ++i) s += l[i];
    return s;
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

  static GI index(int64_t stride) {
    return _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                              _mm256_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const T* base, GI idx, int lo, int hi) {
    return _mm512_mask_i32gather_pd(_mm512_setzero_pd(), static_cast<__mmask8>(lane_mask16(lo, hi)),
                                    idx, base, 8);
  }

  static PI perm_index(const int* rel) {
    alignas(64) int64_t v[8];
    for (int l = 0; l < 8; ++l) v[l] = rel[l];
    return _mm512_load_si512(v);
  }
  static PI perm_index(const uint8_t* rel) {
    return _mm512_cvtepu8_epi64(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(rel)));
  }
  static PI perm_index(R rel) { return _mm512_cvttpd_epi64(rel); }
  static R perm2(R lo, PI i, R hi) { return _mm512_permutex2var_pd(lo, i, hi); }
  static R perm2z(M m, R lo, PI i, R hi) { return _mm512_maskz_permutex2var_pd(m, lo, i, hi); }

  static void store_index(int64_t* p, R v) { _mm512_storeu_si512(p, _mm512_cvttpd_epi64(v)); }
};

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
