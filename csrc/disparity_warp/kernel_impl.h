// The disparity-warp algorithm, included once per ISA by kernel_<isa>.cpp inside an
// ISA-specific namespace (ES_ISA_NS), after that file's `#pragma GCC target`. The file
// also sets ES_WARP_SIMD (0 scalar, 2 AVX2+FMA, 3 AVX-512): g++ does not define
// __AVX2__ / __AVX512F__ for a target pragma, so the intrinsics are chosen by hand.
//
// Per row (b, y) the sampling plan (two tap indices and four coefficients per x) is
// computed once from the disparity and reused for every channel. Every pass is then a
// gather, so each output element is written once, by one work item, in a fixed order:
// - forward and disparity gradient: output x reads F[i0[x]] and F[i1[x]];
// - feature gradient, a scatter along the row, becomes a gather per target t through
//   a per-row CSR list of the (x, weight) pairs whose taps land on t (x ascending).
// The SIMD paths cut a row into blocks of L outputs. Where all sources of a block lie
// in a window of 2L elements (true wherever the disparity is smooth) the block costs
// two window loads and a few two-source permutes; other blocks and the row tail run
// scalar code that sums the same terms in the same order.
#ifndef ES_ISA_NS
#error "include through kernel_<isa>.cpp"
#endif
#ifndef ES_WARP_SIMD
#error "kernel_<isa>.cpp must define ES_WARP_SIMD"
#endif

#include <cstdint>
#include <cstring>

#if ES_WARP_SIMD
#include <immintrin.h>
#endif

#include "disparity_warp/kernel.h"

namespace edgestereo {
namespace disparity_warp {
namespace ES_ISA_NS {
namespace {

// Builtins, not <cmath>: no inline function compiled for this ISA can leak into
// another ISA's code through the linker.
inline float floor_(float v) { return __builtin_floorf(v); }
inline double floor_(double v) { return __builtin_floor(v); }

// ---------------------------------------------------------------------------
// The sampling plan of one row, shared by all channels. Sample x reads taps i0 and
// i1 (x0 = floor(xs) and x0 + 1, clamped into the row) with
//     out[x] = wa * F[i0] + wb * F[i1],    d out[x] / d disparity[x] = ga * F[i0] + gb * F[i1].
// A tap outside the row has weight 0; a pixel that samples nothing has all four 0.
template <class T>
struct Plan {
  int64_t* i0;
  int64_t* i1;
  T* wa;
  T* wb;
  T* ga;
  T* gb;
};

template <class T>
void plan_row(const Shape& s, const T* disp, const Plan<T>& p, T* mask, int64_t xb = 0) {
  const int64_t W = s.W;
  const T last = T(W - 1);
  for (int64_t x = xb; x < W; ++x) {
    T xs = T(x) - disp[x];
    bool valid, slope;  // slope: the position moves with the disparity (not clamped)
    if (s.border) {
      // Finite positions are clamped to [0, W - 1]; clamped ones, and (as in
      // grid_sample) the two borders themselves, pass no disparity gradient.
      valid = __builtin_isfinite(xs);
      slope = valid && xs > T(0) && xs < last;
      if (valid) xs = xs < T(0) ? T(0) : (xs > last ? last : xs);
    } else {
      // Some tap lies inside the row iff -1 <= xs < W. Tested in floating point
      // (false for NaN and +-inf) before anything becomes an integer.
      valid = xs >= T(-1) && xs < T(W);
      slope = valid;
    }
    if (mask) mask[x] = (valid && xs >= T(0) && xs <= last) ? T(1) : T(0);
    if (!valid) {
      p.i0[x] = p.i1[x] = 0;
      p.wa[x] = p.wb[x] = p.ga[x] = p.gb[x] = T(0);
      continue;
    }
    const T fl = floor_(xs);
    const T w = xs - fl;
    // x0 is in [-1, W - 1], except that for float and W > 2^24 T(W - 1) can round up:
    // both taps are range-checked, so no rounding ever yields an index outside the row.
    const int64_t x0 = static_cast<int64_t>(fl);
    const bool v0 = x0 >= 0 && x0 < W, v1 = x0 + 1 >= 0 && x0 + 1 < W;
    p.i0[x] = v0 ? x0 : 0;
    p.i1[x] = v1 ? x0 + 1 : W - 1;
    p.wa[x] = v0 ? T(1) - w : T(0);
    p.wb[x] = v1 ? w : T(0);
    // d out / d xs = F'[x0 + 1] - F'[x0] (F' zero outside), and xs = x - disparity.
    p.ga[x] = slope && v0 ? T(1) : T(0);
    p.gb[x] = slope && v1 ? T(-1) : T(0);
  }
}

// The feature-gradient gather lists: targets t have entries off[t] .. off[t+1] - 1,
// each a source x and its weight, in increasing x (taps with weight 0 are left out,
// so whatever grad_out holds at a pixel that samples nothing stays there).
template <class T>
struct Csr {
  int64_t* off;  // [W + 1]
  int64_t* cur;  // [W], fill cursors
  int64_t* src;  // [2W]
  T* wt;         // [2W]
};

template <class T>
void plan_csr(const Plan<T>& p, int64_t W, const Csr<T>& q) {
  for (int64_t t = 0; t <= W; ++t) q.off[t] = 0;
  for (int64_t x = 0; x < W; ++x) {
    if (p.wa[x] != T(0)) ++q.off[p.i0[x] + 1];
    if (p.wb[x] != T(0)) ++q.off[p.i1[x] + 1];
  }
  for (int64_t t = 0; t < W; ++t) {
    q.off[t + 1] += q.off[t];
    q.cur[t] = q.off[t];
  }
  for (int64_t x = 0; x < W; ++x) {
    if (p.wa[x] != T(0)) {
      const int64_t e = q.cur[p.i0[x]]++;
      q.src[e] = x;
      q.wt[e] = p.wa[x];
    }
    if (p.wb[x] != T(0)) {
      const int64_t e = q.cur[p.i1[x]]++;
      q.src[e] = x;
      q.wt[e] = p.wb[x];
    }
  }
}

template <class T>
inline void forward_range(const Plan<T>& p, const T* F, T* out, int64_t xb, int64_t xe) {
  for (int64_t x = xb; x < xe; ++x) out[x] = p.wa[x] * F[p.i0[x]] + p.wb[x] * F[p.i1[x]];
}

template <class T>
inline void scatter_range(const Csr<T>& q, const T* g, T* gf, int64_t tb, int64_t te) {
  for (int64_t t = tb; t < te; ++t) {
    T acc = T(0);
    for (int64_t e = q.off[t]; e < q.off[t + 1]; ++e) acc += q.wt[e] * g[q.src[e]];
    gf[t] = acc;
  }
}

// ---------------------------------------------------------------------------
// A window of 2L elements of a row starting at `base`; `avail` of them are inside it.
struct Window {
  int64_t base;
  int32_t avail;  // min(W - base, 2L)
  int32_t n;      // forward blocks: 1 if the block fits; feature-gradient blocks: slots
                  // (0: all zero), or -1: run the scalar code
};

inline Window make_window(int64_t lo, int64_t hi, int64_t W, int L) {
  Window win;
  win.base = lo;
  win.avail = static_cast<int32_t>(W - lo < 2 * L ? W - lo : 2 * L);
  win.n = hi - lo < 2 * L ? 1 : -1;
  return win;
}

// SIMD traits: V::L lanes; a window of 2L elements is held in two registers (lo, hi)
// and read with two-source permutes. idx() expands window positions stored as bytes
// (feature-gradient slots), encode() writes them as an index register (tap blocks);
// plan() (AVX-512 only, kVectorPlan) is plan_row + plan_tap_blocks for one block.
struct NoSimd {
  static constexpr int L = 1;
};

#if ES_WARP_SIMD == 3
struct VecF {
  static constexpr int L = 16;
  using T = float;
  using V = __m512;
  using I = __m512i;
  static V zero() { return _mm512_setzero_ps(); }
  static V load(const T* p) { return _mm512_loadu_ps(p); }
  static V load_n(const T* p, int64_t n) {  // n in [1, L]; lanes >= n are 0 and not read
    return _mm512_maskz_loadu_ps(static_cast<__mmask16>((1u << n) - 1u), p);
  }
  static void store(T* p, V v) { _mm512_storeu_ps(p, v); }
  static void stream(T* p, V v) { _mm512_stream_ps(p, v); }  // p 64-byte aligned
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm512_cvtepu8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  }
  // Window positions as the permute wants them, written at plan time.
  static void encode(const int* rel, I* image) {
    alignas(64) int32_t v[16];
    for (int l = 0; l < 16; ++l) v[l] = rel[l];
    *image = _mm512_load_si512(v);
  }
  static V perm2(V lo, I i, V hi) { return _mm512_permutex2var_ps(lo, i, hi); }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    return _mm512_maskz_permutex2var_ps(static_cast<__mmask16>(m), lo, i, hi);
  }
  static constexpr bool kVectorPlan = true;

  // The plan of lanes x .. x + 15 (plan_row's arithmetic, lane-parallel; W < 2^24 so
  // every position is exact) and their block window, in one pass.
  template <class Block>
  static void plan(const Shape& s, const T* disp, int64_t x, const Plan<T>& p, T* mask,
                   Block& b) {
    const V zero = _mm512_setzero_ps(), one = _mm512_set1_ps(1.0f);
    const V last = _mm512_set1_ps(float(s.W - 1));
    const V iota = _mm512_setr_ps(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    V xs = _mm512_sub_ps(_mm512_add_ps(_mm512_set1_ps(float(x)), iota), _mm512_loadu_ps(disp + x));
    __mmask16 valid, slope;
    if (s.border) {
      valid = _mm512_cmp_ps_mask(_mm512_sub_ps(xs, xs), zero, _CMP_EQ_OQ);  // finite
      slope = valid & _mm512_cmp_ps_mask(xs, zero, _CMP_GT_OQ) &
              _mm512_cmp_ps_mask(xs, last, _CMP_LT_OQ);
      xs = _mm512_min_ps(_mm512_max_ps(xs, zero), last);
    } else {
      valid = _mm512_cmp_ps_mask(xs, _mm512_set1_ps(-1.0f), _CMP_GE_OQ) &
              _mm512_cmp_ps_mask(xs, _mm512_set1_ps(float(s.W)), _CMP_LT_OQ);
      slope = valid;
    }
    xs = _mm512_maskz_mov_ps(valid, xs);  // nothing else reaches the integer conversion
    if (mask) {
      const __mmask16 in = valid & _mm512_cmp_ps_mask(xs, zero, _CMP_GE_OQ) &
                           _mm512_cmp_ps_mask(xs, last, _CMP_LE_OQ);
      _mm512_storeu_ps(mask + x, _mm512_maskz_mov_ps(in, one));
    }
    const V fl = _mm512_roundscale_ps(xs, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const V w = _mm512_sub_ps(xs, fl);
    const I x0 = _mm512_cvttps_epi32(fl);  // in [-1, W - 1]
    const I x1 = _mm512_add_epi32(x0, _mm512_set1_epi32(1));
    const __mmask16 v0 = valid & _mm512_cmpge_epi32_mask(x0, _mm512_setzero_si512());
    const __mmask16 v1 = valid & _mm512_cmplt_epi32_mask(x1, _mm512_set1_epi32(int(s.W)));
    const I i0 = _mm512_maskz_mov_epi32(v0, x0);
    const I i1 = _mm512_mask_mov_epi32(_mm512_maskz_mov_epi32(valid, _mm512_set1_epi32(int(s.W - 1))),
                                       v1, x1);
    const V wa = _mm512_maskz_sub_ps(v0, one, w), wb = _mm512_maskz_mov_ps(v1, w);
    _mm512_storeu_ps(p.wa + x, wa);
    _mm512_storeu_ps(p.wb + x, wb);
    _mm512_storeu_ps(p.ga + x, _mm512_maskz_mov_ps(slope & v0, one));
    _mm512_storeu_ps(p.gb + x, _mm512_maskz_mov_ps(slope & v1, _mm512_set1_ps(-1.0f)));
    _mm512_storeu_si512(p.i0 + x, _mm512_cvtepi32_epi64(_mm512_castsi512_si256(i0)));
    _mm512_storeu_si512(p.i0 + x + 8, _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64(i0, 1)));
    _mm512_storeu_si512(p.i1 + x, _mm512_cvtepi32_epi64(_mm512_castsi512_si256(i1)));
    _mm512_storeu_si512(p.i1 + x + 8, _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64(i1, 1)));
    // Lanes reading a tap for the output or a gradient (reads_taps).
    const __mmask16 reads = _mm512_cmp_ps_mask(wa, zero, _CMP_NEQ_UQ) |
                            _mm512_cmp_ps_mask(wb, zero, _CMP_NEQ_UQ) | (slope & (v0 | v1));
    int64_t lo = 0, hi = 0;
    if (reads) {
      lo = _mm512_mask_reduce_min_epi32(reads, i0);
      hi = _mm512_mask_reduce_max_epi32(reads, i1);
    }
    b.win = make_window(lo, hi, s.W, L);
    const I base = _mm512_set1_epi32(int(lo));
    b.rel0 = _mm512_maskz_sub_epi32(reads, i0, base);
    b.rel1 = _mm512_maskz_sub_epi32(reads, i1, base);
    _mm512_storeu_ps(b.wa, wa);
    _mm512_storeu_ps(b.wb, wb);
  }
};
struct VecD {
  static constexpr int L = 8;
  using T = double;
  using V = __m512d;
  using I = __m512i;
  static V zero() { return _mm512_setzero_pd(); }
  static V load(const T* p) { return _mm512_loadu_pd(p); }
  static V load_n(const T* p, int64_t n) {
    return _mm512_maskz_loadu_pd(static_cast<__mmask8>((1u << n) - 1u), p);
  }
  static void store(T* p, V v) { _mm512_storeu_pd(p, v); }
  static void stream(T* p, V v) { _mm512_stream_pd(p, v); }
  static V add(V a, V b) { return _mm512_add_pd(a, b); }
  static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_pd(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm512_cvtepu8_epi64(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
  }
  static void encode(const int* rel, I* image) {
    alignas(64) int64_t v[8];
    for (int l = 0; l < 8; ++l) v[l] = rel[l];
    *image = _mm512_load_si512(v);
  }
  static V perm2(V lo, I i, V hi) { return _mm512_permutex2var_pd(lo, i, hi); }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    return _mm512_maskz_permutex2var_pd(static_cast<__mmask8>(m), lo, i, hi);
  }
  static constexpr bool kVectorPlan = true;

  template <class Block>
  static void plan(const Shape& s, const T* disp, int64_t x, const Plan<T>& p, T* mask,
                   Block& b) {
    const V zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
    const V last = _mm512_set1_pd(double(s.W - 1));
    const V iota = _mm512_setr_pd(0, 1, 2, 3, 4, 5, 6, 7);
    V xs = _mm512_sub_pd(_mm512_add_pd(_mm512_set1_pd(double(x)), iota), _mm512_loadu_pd(disp + x));
    __mmask8 valid, slope;
    if (s.border) {
      valid = _mm512_cmp_pd_mask(_mm512_sub_pd(xs, xs), zero, _CMP_EQ_OQ);
      slope = valid & _mm512_cmp_pd_mask(xs, zero, _CMP_GT_OQ) &
              _mm512_cmp_pd_mask(xs, last, _CMP_LT_OQ);
      xs = _mm512_min_pd(_mm512_max_pd(xs, zero), last);
    } else {
      valid = _mm512_cmp_pd_mask(xs, _mm512_set1_pd(-1.0), _CMP_GE_OQ) &
              _mm512_cmp_pd_mask(xs, _mm512_set1_pd(double(s.W)), _CMP_LT_OQ);
      slope = valid;
    }
    xs = _mm512_maskz_mov_pd(valid, xs);
    if (mask) {
      const __mmask8 in = valid & _mm512_cmp_pd_mask(xs, zero, _CMP_GE_OQ) &
                          _mm512_cmp_pd_mask(xs, last, _CMP_LE_OQ);
      _mm512_storeu_pd(mask + x, _mm512_maskz_mov_pd(in, one));
    }
    const V fl = _mm512_roundscale_pd(xs, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const V w = _mm512_sub_pd(xs, fl);
    const I x0 = _mm512_cvttpd_epi64(fl);
    const I x1 = _mm512_add_epi64(x0, _mm512_set1_epi64(1));
    const __mmask8 v0 = valid & _mm512_cmpge_epi64_mask(x0, _mm512_setzero_si512());
    const __mmask8 v1 = valid & _mm512_cmplt_epi64_mask(x1, _mm512_set1_epi64(s.W));
    const I i0 = _mm512_maskz_mov_epi64(v0, x0);
    const I i1 = _mm512_mask_mov_epi64(_mm512_maskz_mov_epi64(valid, _mm512_set1_epi64(s.W - 1)),
                                       v1, x1);
    const V wa = _mm512_maskz_sub_pd(v0, one, w), wb = _mm512_maskz_mov_pd(v1, w);
    _mm512_storeu_pd(p.wa + x, wa);
    _mm512_storeu_pd(p.wb + x, wb);
    _mm512_storeu_pd(p.ga + x, _mm512_maskz_mov_pd(slope & v0, one));
    _mm512_storeu_pd(p.gb + x, _mm512_maskz_mov_pd(slope & v1, _mm512_set1_pd(-1.0)));
    _mm512_storeu_si512(p.i0 + x, i0);
    _mm512_storeu_si512(p.i1 + x, i1);
    const __mmask8 reads = _mm512_cmp_pd_mask(wa, zero, _CMP_NEQ_UQ) |
                           _mm512_cmp_pd_mask(wb, zero, _CMP_NEQ_UQ) | (slope & (v0 | v1));
    int64_t lo = 0, hi = 0;
    if (reads) {
      lo = _mm512_mask_reduce_min_epi64(reads, i0);
      hi = _mm512_mask_reduce_max_epi64(reads, i1);
    }
    b.win = make_window(lo, hi, s.W, L);
    const I base = _mm512_set1_epi64(lo);
    b.rel0 = _mm512_maskz_sub_epi64(reads, i0, base);
    b.rel1 = _mm512_maskz_sub_epi64(reads, i1, base);
    _mm512_storeu_pd(b.wa, wa);
    _mm512_storeu_pd(b.wb, wb);
  }
};
#elif ES_WARP_SIMD == 2
struct VecF {
  static constexpr int L = 8;
  static constexpr bool kVectorPlan = false;
  using T = float;
  using V = __m256;
  using I = __m256i;
  static V zero() { return _mm256_setzero_ps(); }
  static V load(const T* p) { return _mm256_loadu_ps(p); }
  static V load_n(const T* p, int64_t n) {  // vmaskmov: masked lanes are not read
    const __m256i lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_maskload_ps(p, _mm256_cmpgt_epi32(_mm256_set1_epi32(int(n)), lanes));
  }
  static void store(T* p, V v) { _mm256_storeu_ps(p, v); }
  static void stream(T* p, V v) { _mm256_stream_ps(p, v); }  // p 32-byte aligned
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
  }
  static void encode(const int* rel, I* image) {
    alignas(32) int32_t v[8];
    for (int l = 0; l < 8; ++l) v[l] = rel[l];
    *image = _mm256_load_si256(reinterpret_cast<const __m256i*>(v));
  }
  // Two-source permute from one-source ones: vpermps uses the low 3 index bits;
  // bit 3 (moved to the sign bit) picks the register.
  static V perm2(V lo, I i, V hi) {
    return _mm256_blendv_ps(_mm256_permutevar8x32_ps(lo, i), _mm256_permutevar8x32_ps(hi, i),
                            _mm256_castsi256_ps(_mm256_slli_epi32(i, 28)));
  }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    const __m256i bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    const __m256i keep =
        _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(m)), bits), bits);
    return _mm256_and_ps(perm2(lo, i, hi), _mm256_castsi256_ps(keep));
  }
};
struct VecD {
  static constexpr int L = 4;
  static constexpr bool kVectorPlan = false;
  using T = double;
  using V = __m256d;
  using I = __m256i;  // 8 x int32: the float-lane pair (2k, 2k + 1) of each double k
  static V zero() { return _mm256_setzero_pd(); }
  static V load(const T* p) { return _mm256_loadu_pd(p); }
  static V load_n(const T* p, int64_t n) {
    const __m256i lanes = _mm256_setr_epi64x(0, 1, 2, 3);
    return _mm256_maskload_pd(p, _mm256_cmpgt_epi64(_mm256_set1_epi64x(n), lanes));
  }
  static void store(T* p, V v) { _mm256_storeu_pd(p, v); }
  static void stream(T* p, V v) { _mm256_stream_pd(p, v); }
  static V add(V a, V b) { return _mm256_add_pd(a, b); }
  static V mul(V a, V b) { return _mm256_mul_pd(a, b); }
  static V fmadd(V a, V b, V c) { return _mm256_fmadd_pd(a, b, c); }
  static I idx(const uint8_t* p) {
    int32_t four;
    std::memcpy(&four, p, 4);
    const __m256i k = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(four));
    const __m256i two_k = _mm256_slli_epi64(k, 1);
    return _mm256_or_si256(two_k,
                           _mm256_slli_epi64(_mm256_add_epi64(two_k, _mm256_set1_epi64x(1)), 32));
  }
  static void encode(const int* rel, I* image) {  // float-lane pairs (2k, 2k + 1)
    alignas(32) int32_t v[8];
    for (int l = 0; l < 4; ++l) {
      v[2 * l] = 2 * rel[l];
      v[2 * l + 1] = 2 * rel[l] + 1;
    }
    *image = _mm256_load_si256(reinterpret_cast<const __m256i*>(v));
  }
  static V perm2(V lo, I i, V hi) {
    return _mm256_castps_pd(VecF::perm2(_mm256_castpd_ps(lo), i, _mm256_castpd_ps(hi)));
  }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    const __m256i bits = _mm256_setr_epi64x(1, 2, 4, 8);
    const __m256i keep =
        _mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(int64_t(m)), bits), bits);
    return _mm256_and_pd(perm2(lo, i, hi), _mm256_castsi256_pd(keep));
  }
};
#endif

template <class T>
struct Simd {
  using type = NoSimd;
};
#if ES_WARP_SIMD
template <>
struct Simd<float> {
  using type = VecF;
};
template <>
struct Simd<double> {
  using type = VecD;
};
#endif

// Forward / disparity-gradient block: lane l reads window positions rel0[l], rel1[l]
// (kept as the permute's index registers) with weights wa[l], wb[l].
template <class V>
struct TapBlock {
  typename V::I rel0, rel1;
  typename V::T wa[V::L], wb[V::L];
  Window win;
};

// Feature-gradient block: target lane l sums, over slots s < n, w * g[window pos].
constexpr int kMaxSlots = 6;
template <int L, class T>
struct Slot {
  T w[L];
  uint8_t idx[L];
  uint32_t mask;  // lanes with an entry in this slot
};

template <class T>
inline bool reads_taps(const Plan<T>& p, int64_t x) {
  return p.wa[x] != T(0) || p.wb[x] != T(0) || p.ga[x] != T(0) || p.gb[x] != T(0);
}

template <class V, class T>
void plan_tap_blocks(const Plan<T>& p, int64_t W, TapBlock<V>* blocks) {
  constexpr int L = V::L;
  for (int64_t k = 0; k < W / L; ++k) {
    const int64_t x = k * L;
    int64_t lo = W, hi = -1;
    for (int l = 0; l < L; ++l) {
      if (!reads_taps(p, x + l)) continue;
      lo = p.i0[x + l] < lo ? p.i0[x + l] : lo;
      hi = p.i1[x + l] > hi ? p.i1[x + l] : hi;
    }
    if (hi < 0) lo = hi = 0;  // reads nothing: any window will do
    TapBlock<V>& b = blocks[k];
    b.win = make_window(lo, hi, W, L);
    if (b.win.n < 0) continue;
    int rel0[L], rel1[L];
    for (int l = 0; l < L; ++l) {
      const bool used = reads_taps(p, x + l);
      rel0[l] = static_cast<int>(used ? p.i0[x + l] - lo : 0);
      rel1[l] = static_cast<int>(used ? p.i1[x + l] - lo : 0);
      b.wa[l] = p.wa[x + l];
      b.wb[l] = p.wb[x + l];
    }
    V::encode(rel0, &b.rel0);
    V::encode(rel1, &b.rel1);
  }
}

// The row's plan and its tap blocks: lane-parallel where the ISA has a vector plan.
template <class V, class T>
void plan_row_blocks(const Shape& s, const T* disp, const Plan<T>& p, T* mask,
                     TapBlock<V>* taps) {
  if constexpr (V::kVectorPlan) {
    if (s.W < (int64_t(1) << 24)) {
      const int64_t nblk = s.W / V::L;
      for (int64_t k = 0; k < nblk; ++k) V::plan(s, disp, k * V::L, p, mask, taps[k]);
      plan_row(s, disp, p, mask, nblk * V::L);
      return;
    }
  }
  plan_row(s, disp, p, mask);
  plan_tap_blocks<V>(p, s.W, taps);
}

// Slot s of target t holds its s-th CSR entry: the same terms in the same order as
// scatter_range.
template <int L, class T>
void plan_target_blocks(const Csr<T>& q, int64_t W, Window* wins, Slot<L, T>* slots) {
  for (int64_t k = 0; k < W / L; ++k) {
    const int64_t t = k * L;
    int64_t lo = W, hi = -1, n = 0;
    for (int l = 0; l < L; ++l) {
      const int64_t e0 = q.off[t + l], e1 = q.off[t + l + 1];
      if (e1 == e0) continue;
      n = e1 - e0 > n ? e1 - e0 : n;
      lo = q.src[e0] < lo ? q.src[e0] : lo;  // sources ascend within a target
      hi = q.src[e1 - 1] > hi ? q.src[e1 - 1] : hi;
    }
    if (n == 0) {
      wins[k] = Window{0, 0, 0};
      continue;
    }
    wins[k] = make_window(lo, hi, W, L);
    if (wins[k].n < 0 || n > kMaxSlots) {
      wins[k].n = -1;
      continue;
    }
    wins[k].n = static_cast<int32_t>(n);
    Slot<L, T>* sl = slots + k * kMaxSlots;
    for (int s = 0; s < n; ++s) {
      sl[s].mask = 0;
      for (int l = 0; l < L; ++l) {
        const int64_t e = q.off[t + l] + s;
        const bool has = e < q.off[t + l + 1];
        sl[s].w[l] = has ? q.wt[e] : T(0);
        sl[s].idx[l] = static_cast<uint8_t>(has ? q.src[e] - lo : 0);
        sl[s].mask |= has ? 1u << l : 0u;
      }
    }
  }
}

template <class V>
inline void load_window(const typename V::T* row, const Window& win, typename V::V& lo,
                        typename V::V& hi) {
  constexpr int L = V::L;
  const typename V::T* w = row + win.base;
  if (win.avail == 2 * L) {
    lo = V::load(w);
    hi = V::load(w + L);
  } else if (win.avail > L) {
    lo = V::load(w);
    hi = V::load_n(w + L, win.avail - L);
  } else {
    lo = V::load_n(w, win.avail);
    hi = V::zero();
  }
}

template <class T>
constexpr int64_t tap_block_bytes() {
  if constexpr (Simd<T>::type::L > 1) return sizeof(TapBlock<typename Simd<T>::type>);
  return 0;
}

// ---------------------------------------------------------------------------
// Scratch memory of one call (one chunk of rows): the plan and the block tables.
template <class T, int L>
struct Scratch {
  Plan<T> plan;
  Csr<T> csr;
  void* taps;  // TapBlock<V>[W / L]
  Window* wins;
  Slot<L, T>* slots;
};

inline int64_t align64(int64_t n) { return (n + 63) & ~int64_t(63); }

// Lays the scratch out at `base` (or only sizes it, base == nullptr); returns bytes.
template <class T, int L>
int64_t carve(const Shape& s, bool backward, char* base, Scratch<T, L>* sc) {
  const int64_t W = s.W, nblk = L > 1 ? W / L : 0;
  int64_t off = 0;
  auto take = [&](int64_t bytes) -> char* {
    char* p = base ? base + off : nullptr;
    off += align64(bytes);
    return p;
  };
  sc->plan.i0 = reinterpret_cast<int64_t*>(take(W * 8));
  sc->plan.i1 = reinterpret_cast<int64_t*>(take(W * 8));
  sc->plan.wa = reinterpret_cast<T*>(take(W * sizeof(T)));
  sc->plan.wb = reinterpret_cast<T*>(take(W * sizeof(T)));
  sc->plan.ga = reinterpret_cast<T*>(take(W * sizeof(T)));
  sc->plan.gb = reinterpret_cast<T*>(take(W * sizeof(T)));
  sc->taps = take(nblk * tap_block_bytes<T>());
  sc->csr = Csr<T>{};
  sc->wins = nullptr;
  sc->slots = nullptr;
  if (backward) {
    sc->csr.off = reinterpret_cast<int64_t*>(take((W + 1) * 8));
    sc->csr.cur = reinterpret_cast<int64_t*>(take(W * 8));
    sc->csr.src = reinterpret_cast<int64_t*>(take(2 * W * 8));
    sc->csr.wt = reinterpret_cast<T*>(take(2 * W * sizeof(T)));
    sc->wins = reinterpret_cast<Window*>(take(nblk * sizeof(Window)));
    sc->slots = reinterpret_cast<Slot<L, T>*>(take(nblk * kMaxSlots * sizeof(Slot<L, T>)));
  }
  return off;
}

int64_t scratch_bytes(const Shape& s, int64_t elem_size, bool backward) {
  if (elem_size == 4) {
    Scratch<float, Simd<float>::type::L> sc;
    return carve(s, backward, nullptr, &sc);
  }
  Scratch<double, Simd<double>::type::L> sc;
  return carve(s, backward, nullptr, &sc);
}

// Outputs far larger than the caches are written with streaming stores: no read for
// ownership of lines that are about to be overwritten whole (a third of the forward's
// memory traffic). Smaller ones stay in cache for whatever reads them next.
constexpr int64_t kStreamBytes = int64_t(16) << 20;

template <class T, int L>
inline bool streams(const Shape& s, const T* base) {
  return s.B * s.C * s.H * s.W * int64_t(sizeof(T)) >= kStreamBytes && s.W % L == 0 &&
         reinterpret_cast<uintptr_t>(base) % (L * sizeof(T)) == 0;
}

inline void fence_streams() {
#if ES_WARP_SIMD
  _mm_sfence();  // streaming stores are weakly ordered: publish them before returning
#endif
}

// The SIMD rows run block-outer, channel-inner: a block's indices and weights stay in
// registers for all C channels, whose rows are H * W elements apart. The hardware
// prefetcher cannot follow C interleaved streams, so each channel fetches its line
// kAhead blocks ahead (into the next row, which follows in memory, near the row end).
constexpr int64_t kAhead = 4;

template <class T>
inline void prefetch_read(const T* base, int64_t at, int64_t size) {
  if (at < size) __builtin_prefetch(base + at, 0, 3);
}
template <class T>
inline void prefetch_write(T* base, int64_t at, int64_t size) {
  if (at < size) __builtin_prefetch(base + at, 1, 3);
}

// One work item's rows for a group of channels.
template <class T>
struct Rows {
  int64_t C, W, HW;  // channels in the group, row length, channel stride
  int64_t start;     // offset of the group's first row in the tensors
  int64_t size;      // elements in each [B, C, H, W] tensor (prefetch bound)
  bool first;        // the group starts at channel 0 (disparity-gradient sums start at 0)
};

// Channels are walked in groups of kGroup per block: the group's lines of one block
// share an L1 set when the channel stride is a multiple of 4 KB (any W * H * 4 that is),
// so a group must stay well within the 12 ways.
#ifndef ES_WARP_GROUP
#define ES_WARP_GROUP 4
#endif
constexpr int64_t kGroup = ES_WARP_GROUP;

template <class V, bool kFull, bool kStream>
void forward_block(const Rows<typename V::T>& r, const TapBlock<V>& blk, const typename V::T* F,
                   typename V::T* out, int64_t x) {
  using T = typename V::T;
  constexpr int L = V::L;
  const typename V::I r0 = blk.rel0, r1 = blk.rel1;
  const typename V::V wa = V::load(blk.wa), wb = V::load(blk.wb);
  const int64_t base = blk.win.base;
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(F, row + base + kAhead * L, r.size);
    if (!kStream) prefetch_write(out, row + x + kAhead * L, r.size);
    typename V::V lo, hi;
    if (kFull) {
      lo = V::load(F + row + base);
      hi = V::load(F + row + base + L);
    } else {
      load_window<V>(F + row, blk.win, lo, hi);
    }
    const typename V::V o = V::fmadd(wa, V::perm2(lo, r0, hi), V::mul(wb, V::perm2(lo, r1, hi)));
    T* dst = out + row + x;
    if (kStream) {
      V::stream(dst, o);
    } else {
      V::store(dst, o);
    }
  }
}

template <class V, bool kStream>
void forward_row_simd(const Rows<typename V::T>& r, const Plan<typename V::T>& plan,
                      const TapBlock<V>* blocks, const typename V::T* F, typename V::T* out) {
  constexpr int L = V::L;
  const int64_t nblk = r.W / L;
  for (int64_t k = 0; k < nblk; ++k) {
    const TapBlock<V>& blk = blocks[k];
    const int64_t x = k * L;
    if (blk.win.n < 0) {
      for (int64_t c = 0; c < r.C; ++c) {
        const int64_t row = r.start + c * r.HW;
        forward_range(plan, F + row, out + row, x, x + L);
      }
    } else if (blk.win.avail == 2 * L) {
      forward_block<V, true, kStream>(r, blk, F, out, x);
    } else {
      forward_block<V, false, kStream>(r, blk, F, out, x);
    }
  }
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    forward_range(plan, F + row, out + row, nblk * L, r.W);
  }
}

template <class T>
void forward(const Shape& s, const Pointers<T>& p, void* scratch, int64_t begin, int64_t end) {
  using V = typename Simd<T>::type;
  constexpr int L = V::L;
  Scratch<T, L> sc;
  carve(s, false, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W, HW = H * W;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    T* mask = p.mask ? p.mask + item * W : nullptr;
    const Rows<T> r{C, W, HW, (b * C * H + y) * W, s.B * C * HW, true};
    if constexpr (L > 1) {
      TapBlock<V>* blocks = static_cast<TapBlock<V>*>(sc.taps);
      plan_row_blocks<V>(s, p.disparity + item * W, sc.plan, mask, blocks);
      const bool nt = streams<T, L>(s, p.out);
      for (int64_t c0 = 0; c0 < C; c0 += kGroup) {
        const Rows<T> rg{C - c0 < kGroup ? C - c0 : kGroup, W, HW, r.start + c0 * HW, r.size,
                         c0 == 0};
        if (nt) {
          forward_row_simd<V, true>(rg, sc.plan, blocks, p.features, p.out);
        } else {
          forward_row_simd<V, false>(rg, sc.plan, blocks, p.features, p.out);
        }
      }
    } else {
      plan_row(s, p.disparity + item * W, sc.plan, mask);
      for (int64_t c = 0; c < C; ++c) {
        const int64_t row = r.start + c * HW;
        forward_range(sc.plan, p.features + row, p.out + row, 0, W);
      }
    }
  }
  fence_streams();
}

// Disparity gradient of block k, summed over channels c = 0, 1, ... in a register.
template <class V>
void slope_block(const Rows<typename V::T>& r, const Plan<typename V::T>& plan,
                 const TapBlock<V>& blk, const typename V::T* F, const typename V::T* g,
                 typename V::T* gd, int64_t x) {
  constexpr int L = V::L;
  const typename V::I r0 = blk.rel0, r1 = blk.rel1;
  const typename V::V ga = V::load(plan.ga + x), gb = V::load(plan.gb + x);
  const int64_t base = blk.win.base;
  typename V::V acc = r.first ? V::zero() : V::load(gd + x);
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(F, row + base + kAhead * L, r.size);
    typename V::V lo, hi;
    load_window<V>(F + row, blk.win, lo, hi);
    const typename V::V slope = V::fmadd(ga, V::perm2(lo, r0, hi), V::mul(gb, V::perm2(lo, r1, hi)));
    acc = V::fmadd(V::load(g + row + x), slope, acc);
  }
  V::store(gd + x, acc);
}

// The same sums for lanes [xb, xe) in scalar code (blocks whose taps do not fit, tail).
template <class T>
void slope_lanes(const Rows<T>& r, const Plan<T>& plan, const T* F, const T* g, T* gd,
                 int64_t xb, int64_t xe) {
  for (int64_t x = xb; x < xe; ++x) {
    T acc = r.first ? T(0) : gd[x];
    for (int64_t c = 0; c < r.C; ++c) {
      const int64_t row = r.start + c * r.HW;
      acc += g[row + x] * (plan.ga[x] * F[row + plan.i0[x]] + plan.gb[x] * F[row + plan.i1[x]]);
    }
    gd[x] = acc;
  }
}

// Feature gradient of block k: N slots, each a masked permute of the g window.
template <class V, int N, bool kStream>
void gather_block(const Rows<typename V::T>& r, const Window& win,
                  const Slot<V::L, typename V::T>* sl, const typename V::T* g,
                  typename V::T* gf, int64_t x) {
  constexpr int L = V::L;
  typename V::V w[N];
  typename V::I idx[N];
  uint32_t mask[N];
  for (int j = 0; j < N; ++j) {
    w[j] = V::load(sl[j].w);
    idx[j] = V::idx(sl[j].idx);
    mask[j] = sl[j].mask;
  }
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(g, row + win.base + kAhead * L, r.size);
    if (!kStream) prefetch_write(gf, row + x + kAhead * L, r.size);
    typename V::V lo, hi;
    load_window<V>(g + row, win, lo, hi);
    typename V::V acc = V::mul(w[0], V::perm2z(mask[0], lo, idx[0], hi));
    for (int j = 1; j < N; ++j) acc = V::fmadd(w[j], V::perm2z(mask[j], lo, idx[j], hi), acc);
    if (kStream) {
      V::stream(gf + row + x, acc);
    } else {
      V::store(gf + row + x, acc);
    }
  }
}

template <class V, bool kStream>
void gather_block_n(const Rows<typename V::T>& r, const Window& win,
                    const Slot<V::L, typename V::T>* sl, const typename V::T* g,
                    typename V::T* gf, int64_t x) {
  static_assert(kMaxSlots == 6, "one case per slot count");
  switch (win.n) {
    case 1: gather_block<V, 1, kStream>(r, win, sl, g, gf, x); break;
    case 2: gather_block<V, 2, kStream>(r, win, sl, g, gf, x); break;
    case 3: gather_block<V, 3, kStream>(r, win, sl, g, gf, x); break;
    case 4: gather_block<V, 4, kStream>(r, win, sl, g, gf, x); break;
    case 5: gather_block<V, 5, kStream>(r, win, sl, g, gf, x); break;
    default: gather_block<V, 6, kStream>(r, win, sl, g, gf, x); break;
  }
}

template <class V, bool kStream>
void backward_row_simd(const Rows<typename V::T>& r, const Scratch<typename V::T, V::L>& sc,
                       const Pointers<typename V::T>& p, typename V::T* gd) {
  using T = typename V::T;
  constexpr int L = V::L;
  const int64_t nblk = r.W / L;
  const TapBlock<V>* taps = static_cast<const TapBlock<V>*>(sc.taps);
  for (int64_t k = 0; k < nblk; ++k) {
    const int64_t x = k * L;
    if (gd) {
      if (taps[k].win.n < 0) {
        slope_lanes(r, sc.plan, p.features, p.grad_out, gd, x, x + L);
      } else {
        slope_block<V>(r, sc.plan, taps[k], p.features, p.grad_out, gd, x);
      }
    }
    if (p.grad_features) {
      const Window& win = sc.wins[k];
      T* gf = p.grad_features;
      for (int64_t c = 0; win.n <= 0 && c < r.C; ++c) {
        const int64_t row = r.start + c * r.HW;
        if (win.n < 0) {
          scatter_range(sc.csr, p.grad_out + row, gf + row, x, x + L);
        } else {
          V::store(gf + row + x, V::zero());
        }
      }
      if (win.n > 0) gather_block_n<V, kStream>(r, win, sc.slots + k * kMaxSlots, p.grad_out, gf, x);
    }
  }
  if (gd) slope_lanes(r, sc.plan, p.features, p.grad_out, gd, nblk * L, r.W);
  for (int64_t c = 0; p.grad_features && c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    scatter_range(sc.csr, p.grad_out + row, p.grad_features + row, nblk * L, r.W);
  }
}

template <class T>
void backward(const Shape& s, const Pointers<T>& p, void* scratch, int64_t begin, int64_t end) {
  using V = typename Simd<T>::type;
  constexpr int L = V::L;
  Scratch<T, L> sc;
  carve(s, true, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W, HW = H * W;
  const bool need_f = p.grad_features != nullptr, need_d = p.grad_disparity != nullptr;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    const T* disp = p.disparity + item * W;
    const Rows<T> r{C, W, HW, (b * C * H + y) * W, s.B * C * HW, true};
    T* gd = need_d ? p.grad_disparity + item * W : nullptr;
    if constexpr (L > 1) {
      plan_row_blocks<V>(s, disp, sc.plan, static_cast<T*>(nullptr),
                         static_cast<TapBlock<V>*>(sc.taps));
      if (need_f) {
        plan_csr(sc.plan, W, sc.csr);
        plan_target_blocks<L>(sc.csr, W, sc.wins, sc.slots);
      }
      const bool nt = need_f && streams<T, L>(s, p.grad_features);
      if (C == 0 && gd) std::memset(gd, 0, W * sizeof(T));
      // Groups in channel order: each disparity-gradient lane sums c = 0, 1, ... in turn.
      for (int64_t c0 = 0; c0 < C; c0 += kGroup) {
        const Rows<T> rg{C - c0 < kGroup ? C - c0 : kGroup, W, HW, r.start + c0 * HW, r.size,
                         c0 == 0};
        if (nt) {
          backward_row_simd<V, true>(rg, sc, p, gd);
        } else {
          backward_row_simd<V, false>(rg, sc, p, gd);
        }
      }
    } else {
      plan_row(s, disp, sc.plan, static_cast<T*>(nullptr));
      if (need_f) plan_csr(sc.plan, W, sc.csr);
      if (need_d) slope_lanes(r, sc.plan, p.features, p.grad_out, gd, 0, W);
      for (int64_t c = 0; need_f && c < C; ++c) {
        const int64_t row = r.start + c * HW;
        scatter_range(sc.csr, p.grad_out + row, p.grad_features + row, 0, W);
      }
    }
  }
  fence_streams();
}

}  // namespace

extern const Kernels kernels = {
    scratch_bytes, forward<float>, forward<double>, backward<float>, backward<double>,
};

}  // namespace ES_ISA_NS
}  // namespace disparity_warp
}  // namespace edgestereo
