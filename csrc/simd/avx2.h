// The avx2 backend: 32-byte vectors, AVX2 + FMA (16 ymm registers). Included by
// simd.h only, after `#pragma GCC target("avx2,fma,...")`.
//
// Chosen to be cheap on both Intel and AMD Zen (measured on Zen 3, the EPYC of
// csrc/disparity_warp/tuning.h; the Intel figures are from the instruction tables):
// - partial stores (store_n, store_part) are a vector store to the stack and a copy
//   of the lanes, never vmaskmovps, which is a slow microcoded store on Zen 2/3;
//   partial loads use vmaskmovps' load form (one uop on both vendors: masked lanes
//   are not read, so a partial load never touches memory outside the range);
// - gathers (vgatherdps/vgatherdpd) only from small L1-resident buffers, where the
//   ops' patterns leave no cheaper shuffle (correlation's diagonal read-back);
// - the two-source permute is two vpermps and a vblendvps (no vpermt2ps in AVX2);
// - streaming stores (vmovntps) only where a kernel asks for them; each op's
//   tuning.h says for which outputs, from measurements of its write pattern.
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

constexpr int kBytes = 32;      // vector size
constexpr int kRegisters = 16;  // architectural vector registers

// Orders the streaming stores before whatever the caller does next.
inline void stream_fence() { _mm_sfence(); }

// Nonzero bytes in p[0, n).
inline int64_t count_nonzero(const uint8_t* p, int64_t n) {
  int64_t c = 0, i = 0;
  for (; i + 32 <= n; i += 32) {
    const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + i));
    const unsigned zero = unsigned(_mm256_movemask_epi8(_mm256_cmpeq_epi8(b, _mm256_setzero_si256())));
    c += 32 - __builtin_popcount(zero);
  }
  for (; i < n; ++i) c += p[i] != 0;
  return c;
}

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
  using T = float;
  using R = __m256;
  using M = __m256;   // lane mask: all-ones lanes
  using GI = __m256i;  // gather offsets
  using PI = __m256i;  // permute index (window positions 0..15)
  static constexpr int N = 8;

  static R zero() { return _mm256_setzero_ps(); }
  static R set1(T v) { return _mm256_set1_ps(v); }
  static R iota() { return _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7); }

  static R load(const T* p) { return _mm256_load_ps(p); }  // 32-byte aligned
  static R loadu(const T* p) { return _mm256_loadu_ps(p); }
  // Lanes [0, n) from p, the others 0; reads p[0, n) only (n in [0, N]).
  static R load_n(const T* p, int64_t n) { return _mm256_maskload_ps(p, _mm256_castps_si256(lanes(n))); }
  // Lanes l in [lo, hi) get base[first + l], the others 0; reads base[first+lo, first+hi) only.
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    return _mm256_maskload_ps(base + first, lane_mask8(lo, hi));
  }
  static void store(T* p, R v) { _mm256_store_ps(p, v); }
  static void storeu(T* p, R v) { _mm256_storeu_ps(p, v); }
  // Writes p[0, n) only.
  static void store_n(T* p, R v, int64_t n) {
    alignas(32) T t[N];
    _mm256_store_ps(t, v);
    for (int64_t l = 0; l < n && l < N; ++l) p[l] = t[l];
  }
  // Writes base[first + l] for l in [lo, hi) only.
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    alignas(32) T t[N];
    _mm256_store_ps(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  // Non-temporal store of a whole vector; p 32-byte aligned.
  static void stream(T* p, R v) { _mm256_stream_ps(p, v); }
  static R bcast(const T* p) { return _mm256_broadcast_ss(p); }

  static R add(R a, R b) { return _mm256_add_ps(a, b); }
  static R sub(R a, R b) { return _mm256_sub_ps(a, b); }
  static R mul(R a, R b) { return _mm256_mul_ps(a, b); }
  static R fmadd(R a, R b, R c) { return _mm256_fmadd_ps(a, b, c); }
  // min/max return their second operand when one is NaN.
  static R min(R a, R b) { return _mm256_min_ps(a, b); }
  static R max(R a, R b) { return _mm256_max_ps(a, b); }
  static R abs(R a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
  static R floor(R a) { return _mm256_round_ps(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
  static R round(R a) { return _mm256_round_ps(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // As torch.sign: 0 at 0 and at NaN.
  static R sgn(R a) {
    return _mm256_or_ps(_mm256_and_ps(gt(a, zero()), set1(1.0f)), _mm256_and_ps(lt(a, zero()), set1(-1.0f)));
  }
  // p * 2^n for integral n in two exact power-of-two steps, so that 2^(n/2) stays a
  // normal float and a denormal result is rounded once. (A NaN n gives garbage
  // scales, but p is then NaN too.)
  static R ldexp(R p, R n) {
    const __m256i ni = _mm256_cvtps_epi32(n);
    const __m256i k1 = _mm256_srai_epi32(ni, 1);
    const __m256i k2 = _mm256_sub_epi32(ni, k1);
    const __m256i bias = _mm256_set1_epi32(127);
    const R s1 = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k1, bias), 23));
    const R s2 = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k2, bias), 23));
    return _mm256_mul_ps(_mm256_mul_ps(p, s1), s2);
  }

  // Masks (comparisons are ordered: false where a lane is NaN, except ne).
  static M lanes(int64_t n) {
    const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(int(n < N ? n : N)), iota));
  }
  static M bits(uint32_t m) {  // lane l where bit l is set
    const __m256i b = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(m)), b), b));
  }
  static M lt(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
  static M le(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_LE_OQ); }
  static M gt(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
  static M ge(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_GE_OQ); }
  static M eq(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_EQ_OQ); }
  static M ne(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_NEQ_UQ); }  // true for NaN
  static M both(M a, M b) { return _mm256_and_ps(a, b); }
  static M either(M a, M b) { return _mm256_or_ps(a, b); }
  static bool any(M m) { return _mm256_movemask_ps(m) != 0; }
  static int64_t count(M m) { return __builtin_popcount(unsigned(_mm256_movemask_ps(m))); }
  // Lanes whose mask byte m[l] is nonzero, l < n only.
  static M valid(const uint8_t* m, int64_t n) {
    uint64_t bytes = 0;
    if (n >= N) {
      __builtin_memcpy(&bytes, m, 8);
    } else {
      for (int64_t i = 0; i < n; ++i) bytes |= uint64_t(m[i]) << (8 * i);
    }
    const __m256i w = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(int64_t(bytes)));
    const __m256i z = _mm256_cmpeq_epi32(w, _mm256_setzero_si256());
    return _mm256_castsi256_ps(_mm256_xor_si256(z, _mm256_set1_epi32(-1)));
  }
  static R select(M m, R v) { return _mm256_and_ps(m, v); }  // v where m, else +0
  static R select(M m, R a, R b) { return _mm256_blendv_ps(b, a, m); }
  static R keep(R v, int lo, int hi) { return _mm256_and_ps(v, _mm256_castsi256_ps(lane_mask8(lo, hi))); }

  // Smallest / largest of the lanes in m (m not empty).
  static T reduce_min(M m, R v) {
    R r = _mm256_blendv_ps(set1(__builtin_inff()), v, m);
    r = _mm256_min_ps(r, _mm256_permute2f128_ps(r, r, 1));
    r = _mm256_min_ps(r, _mm256_shuffle_ps(r, r, 0x4e));
    r = _mm256_min_ps(r, _mm256_shuffle_ps(r, r, 0xb1));
    return _mm256_cvtss_f32(r);
  }
  static T reduce_max(M m, R v) {
    R r = _mm256_blendv_ps(set1(-__builtin_inff()), v, m);
    r = _mm256_max_ps(r, _mm256_permute2f128_ps(r, r, 1));
    r = _mm256_max_ps(r, _mm256_shuffle_ps(r, r, 0x4e));
    r = _mm256_max_ps(r, _mm256_shuffle_ps(r, r, 0xb1));
    return _mm256_cvtss_f32(r);
  }
  // A float sum accumulated in double lanes.
  struct Acc {
    __m256d lo, hi;
  };
  static Acc acc_zero() { return {_mm256_setzero_pd(), _mm256_setzero_pd()}; }
  static void acc_add(Acc& a, R v) {
    a.lo = _mm256_add_pd(a.lo, _mm256_cvtps_pd(_mm256_castps256_ps128(v)));
    a.hi = _mm256_add_pd(a.hi, _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1)));
  }
  static double acc_sum(const Acc& a) {
    alignas(32) double l[8];
    _mm256_store_pd(l, a.lo);
    _mm256_store_pd(l + 4, a.hi);
    double s = 0;
    for (int i = 0; i < 8; ++i) s += l[i];
    return s;
  }

  // In-place N x N transpose: r[i] lane j -> r[j] lane i.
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

  // Gathers: lane l reads base[l * stride] (32-bit offsets), lanes outside [lo, hi) are 0.
  static GI index(int64_t stride) {
    return _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                              _mm256_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const T* base, GI idx, int lo, int hi) {
    return _mm256_mask_i32gather_ps(_mm256_setzero_ps(), base, idx,
                                    _mm256_castsi256_ps(lane_mask8(lo, hi)), 4);
  }

  // Two-source permutes over a window of 2N elements held in (lo, hi): lane l gets
  // window element idx[l]. The index comes from ints or bytes (0 .. 2N - 1) or from
  // the integral values of a vector.
  static PI perm_index(const int* rel) {
    return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rel));
  }
  static PI perm_index(const uint8_t* rel) {
    return _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(rel)));
  }
  static PI perm_index(R rel) { return _mm256_cvttps_epi32(rel); }
  // vpermps uses the low 3 index bits; bit 3 (moved to the sign bit) picks the register.
  static R perm2(R lo, PI i, R hi) {
    return _mm256_blendv_ps(_mm256_permutevar8x32_ps(lo, i), _mm256_permutevar8x32_ps(hi, i),
                            _mm256_castsi256_ps(_mm256_slli_epi32(i, 28)));
  }
  static R perm2z(M m, R lo, PI i, R hi) { return _mm256_and_ps(perm2(lo, i, hi), m); }

  // Stores the (integral) lanes of v as int64 at p[0, N).
  static void store_index(int64_t* p, R v) {
    const __m256i i = _mm256_cvttps_epi32(v);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), _mm256_cvtepi32_epi64(_mm256_castsi256_si128(i)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(p + 4), _mm256_cvtepi32_epi64(_mm256_extracti128_si256(i, 1)));
  }
};

template <>
struct Vec<double> {
  using T = double;
  using R = __m256d;
  using M = __m256d;
  using GI = __m128i;
  // The float-lane pair (2k, 2k + 1) of each double k: vpermps moves doubles as pairs.
  using PI = __m256i;
  static constexpr int N = 4;

  static R zero() { return _mm256_setzero_pd(); }
  static R set1(T v) { return _mm256_set1_pd(v); }
  static R iota() { return _mm256_setr_pd(0, 1, 2, 3); }

  static R load(const T* p) { return _mm256_load_pd(p); }
  static R loadu(const T* p) { return _mm256_loadu_pd(p); }
  static R load_n(const T* p, int64_t n) { return _mm256_maskload_pd(p, _mm256_castpd_si256(lanes(n))); }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    return _mm256_maskload_pd(base + first, lane_mask4(lo, hi));
  }
  static void store(T* p, R v) { _mm256_store_pd(p, v); }
  static void storeu(T* p, R v) { _mm256_storeu_pd(p, v); }
  static void store_n(T* p, R v, int64_t n) {
    alignas(32) T t[N];
    _mm256_store_pd(t, v);
    for (int64_t l = 0; l < n && l < N; ++l) p[l] = t[l];
  }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    alignas(32) T t[N];
    _mm256_store_pd(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  static void stream(T* p, R v) { _mm256_stream_pd(p, v); }
  static R bcast(const T* p) { return _mm256_broadcast_sd(p); }

  static R add(R a, R b) { return _mm256_add_pd(a, b); }
  static R sub(R a, R b) { return _mm256_sub_pd(a, b); }
  static R mul(R a, R b) { return _mm256_mul_pd(a, b); }
  static R fmadd(R a, R b, R c) { return _mm256_fmadd_pd(a, b, c); }
  static R min(R a, R b) { return _mm256_min_pd(a, b); }
  static R max(R a, R b) { return _mm256_max_pd(a, b); }
  static R abs(R a) { return _mm256_andnot_pd(_mm256_set1_pd(-0.0), a); }
  static R floor(R a) { return _mm256_round_pd(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
  static R round(R a) { return _mm256_round_pd(a, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static R sgn(R a) {
    return _mm256_or_pd(_mm256_and_pd(gt(a, zero()), set1(1.0)), _mm256_and_pd(lt(a, zero()), set1(-1.0)));
  }
  static R ldexp(R p, R n) {
    const __m128i ni = _mm256_cvtpd_epi32(n);
    const __m128i k1 = _mm_srai_epi32(ni, 1);
    const __m128i k2 = _mm_sub_epi32(ni, k1);
    const __m256i bias = _mm256_set1_epi64x(1023);
    const R s1 = _mm256_castsi256_pd(_mm256_slli_epi64(_mm256_add_epi64(_mm256_cvtepi32_epi64(k1), bias), 52));
    const R s2 = _mm256_castsi256_pd(_mm256_slli_epi64(_mm256_add_epi64(_mm256_cvtepi32_epi64(k2), bias), 52));
    return _mm256_mul_pd(_mm256_mul_pd(p, s1), s2);
  }

  static M lanes(int64_t n) {
    const __m256i iota = _mm256_setr_epi64x(0, 1, 2, 3);
    return _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(n < N ? n : N), iota));
  }
  static M bits(uint32_t m) {
    const __m256i b = _mm256_setr_epi64x(1, 2, 4, 8);
    return _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(int64_t(m)), b), b));
  }
  static M lt(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
  static M le(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
  static M gt(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
  static M ge(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_GE_OQ); }
  static M eq(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_EQ_OQ); }
  static M ne(R a, R b) { return _mm256_cmp_pd(a, b, _CMP_NEQ_UQ); }
  static M both(M a, M b) { return _mm256_and_pd(a, b); }
  static M either(M a, M b) { return _mm256_or_pd(a, b); }
  static bool any(M m) { return _mm256_movemask_pd(m) != 0; }
  static int64_t count(M m) { return __builtin_popcount(unsigned(_mm256_movemask_pd(m))); }
  static M valid(const uint8_t* m, int64_t n) {
    uint32_t bytes = 0;
    if (n >= N) {
      __builtin_memcpy(&bytes, m, 4);
    } else {
      for (int64_t i = 0; i < n; ++i) bytes |= uint32_t(m[i]) << (8 * i);
    }
    const __m256i w = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(int(bytes)));
    const __m256i z = _mm256_cmpeq_epi64(w, _mm256_setzero_si256());
    return _mm256_castsi256_pd(_mm256_xor_si256(z, _mm256_set1_epi64x(-1)));
  }
  static R select(M m, R v) { return _mm256_and_pd(m, v); }
  static R select(M m, R a, R b) { return _mm256_blendv_pd(b, a, m); }
  static R keep(R v, int lo, int hi) { return _mm256_and_pd(v, _mm256_castsi256_pd(lane_mask4(lo, hi))); }

  static T reduce_min(M m, R v) {
    R r = _mm256_blendv_pd(set1(__builtin_inf()), v, m);
    r = _mm256_min_pd(r, _mm256_permute2f128_pd(r, r, 1));
    r = _mm256_min_pd(r, _mm256_shuffle_pd(r, r, 0x5));
    return _mm256_cvtsd_f64(r);
  }
  static T reduce_max(M m, R v) {
    R r = _mm256_blendv_pd(set1(-__builtin_inf()), v, m);
    r = _mm256_max_pd(r, _mm256_permute2f128_pd(r, r, 1));
    r = _mm256_max_pd(r, _mm256_shuffle_pd(r, r, 0x5));
    return _mm256_cvtsd_f64(r);
  }
  struct Acc {
    __m256d a;
  };
  static Acc acc_zero() { return {_mm256_setzero_pd()}; }
  static void acc_add(Acc& a, R v) { a.a = _mm256_add_pd(a.a, v); }
  static double acc_sum(const Acc& a) {
    alignas(32) double l[4];
    _mm256_store_pd(l, a.a);
    return ((l[0] + l[1]) + l[2]) + l[3];
  }

  static void transpose(R* r) {
    const R t0 = _mm256_unpacklo_pd(r[0], r[1]), t1 = _mm256_unpackhi_pd(r[0], r[1]);
    const R t2 = _mm256_unpacklo_pd(r[2], r[3]), t3 = _mm256_unpackhi_pd(r[2], r[3]);
    r[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
    r[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
    r[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
    r[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
  }

  static GI index(int64_t stride) {
    return _mm_mullo_epi32(_mm_setr_epi32(0, 1, 2, 3), _mm_set1_epi32(static_cast<int>(stride)));
  }
  static R gather(const T* base, GI idx, int lo, int hi) {
    return _mm256_mask_i32gather_pd(_mm256_setzero_pd(), base, idx,
                                    _mm256_castsi256_pd(lane_mask4(lo, hi)), 8);
  }

  static PI perm_index(const int* rel) {  // float-lane pairs (2k, 2k + 1)
    alignas(32) int32_t v[8];
    for (int l = 0; l < 4; ++l) {
      v[2 * l] = 2 * rel[l];
      v[2 * l + 1] = 2 * rel[l] + 1;
    }
    return _mm256_load_si256(reinterpret_cast<const __m256i*>(v));
  }
  static PI perm_index(const uint8_t* rel) {
    int32_t four;
    __builtin_memcpy(&four, rel, 4);
    return pairs(_mm256_cvtepu8_epi64(_mm_cvtsi32_si128(four)));
  }
  static PI perm_index(R rel) { return pairs(_mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(rel))); }
  static R perm2(R lo, PI i, R hi) {
    return _mm256_castps_pd(Vec<float>::perm2(_mm256_castpd_ps(lo), i, _mm256_castpd_ps(hi)));
  }
  static R perm2z(M m, R lo, PI i, R hi) { return _mm256_and_pd(perm2(lo, i, hi), m); }

  static void store_index(int64_t* p, R v) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), _mm256_cvtepi32_epi64(_mm256_cvttpd_epi32(v)));
  }

 private:
  // int64 lanes k -> the int32 pair (2k, 2k + 1) in each.
  static PI pairs(__m256i k) {
    const __m256i two_k = _mm256_slli_epi64(k, 1);
    return _mm256_or_si256(two_k, _mm256_slli_epi64(_mm256_add_epi64(two_k, _mm256_set1_epi64x(1)), 32));
  }
};

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
