// The few vector operations the smoothness kernels need, for one ISA, plus an exp
// built on them. Included only by kernel_impl.h, i.e. inside the ISA namespace
// ES_ISA_NS, with ES_SIMD_LEVEL 0 (portable: GCC vector extensions), 1 (AVX2 + FMA) or 2
// (AVX-512 F/BW/DQ/VL). S = Simd<T> gives:
//   V (a vector of N lanes of T), M (a lane mask), load/store of all lanes or of the
//   first n, lanes(n) (the first n lanes), valid(m, n) (lanes whose mask byte is
//   nonzero, first n only), select(m, v) (v where m, else +0), arithmetic, abs, sgn
//   (as torch.sign: 0 at 0 and at NaN), and Acc: a double accumulator of V sums.
#if !defined(ES_ISA_NS) || !defined(ES_SIMD_LEVEL)
#error "include through kernel_impl.h"
#endif

// (kernel_impl.h includes <cstdint> and <immintrin.h> before opening the namespaces.)

template <class T>
struct Simd;

#if ES_SIMD_LEVEL == 2

template <>
struct Simd<float> {
  using T = float;
  using V = __m512;
  using M = __mmask16;
  static constexpr int64_t N = 16;
  static M lanes(int64_t n) { return n >= N ? M(0xFFFF) : M((1u << n) - 1u); }
  static V zero() { return _mm512_setzero_ps(); }
  static V set1(T x) { return _mm512_set1_ps(x); }
  static V load(const T* p) { return _mm512_loadu_ps(p); }
  static V load(const T* p, int64_t n) { return _mm512_maskz_loadu_ps(lanes(n), p); }
  static void store(T* p, V v) { _mm512_storeu_ps(p, v); }
  static void store(T* p, V v, int64_t n) { _mm512_mask_storeu_ps(p, lanes(n), v); }
  static M valid(const uint8_t* m, int64_t n) {
    const __m128i b = _mm_maskz_loadu_epi8(lanes(n), m);
    return _mm_test_epi8_mask(b, b);
  }
  static M both(M a, M b) { return M(a & b); }
  static int64_t count(M m) { return __builtin_popcount(m); }
  static V select(M m, V v) { return _mm512_maskz_mov_ps(m, v); }
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V sub(V a, V b) { return _mm512_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static V abs(V a) { return _mm512_abs_ps(a); }
  static V sgn(V a) {
    const M gt = _mm512_cmp_ps_mask(a, zero(), _CMP_GT_OQ);
    const M lt = _mm512_cmp_ps_mask(a, zero(), _CMP_LT_OQ);
    return _mm512_mask_mov_ps(_mm512_maskz_mov_ps(gt, set1(1.0f)), lt, set1(-1.0f));
  }
  // min/max return their second operand when one is NaN: a NaN x passes through.
  static V clamp(V x, T lo, T hi) { return _mm512_min_ps(set1(hi), _mm512_max_ps(set1(lo), x)); }
  static V round(V x) { return _mm512_roundscale_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // p * 2^n for integral n; scalef rounds denormal results and overflows to inf.
  static V ldexp(V p, V n) { return _mm512_scalef_ps(p, n); }
  struct Acc {
    __m512d lo, hi;
  };
  static Acc acc_zero() { return {_mm512_setzero_pd(), _mm512_setzero_pd()}; }
  static void acc_add(Acc& a, V v) {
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
};

template <>
struct Simd<double> {
  using T = double;
  using V = __m512d;
  using M = __mmask8;
  static constexpr int64_t N = 8;
  static M lanes(int64_t n) { return n >= N ? M(0xFF) : M((1u << n) - 1u); }
  static V zero() { return _mm512_setzero_pd(); }
  static V set1(T x) { return _mm512_set1_pd(x); }
  static V load(const T* p) { return _mm512_loadu_pd(p); }
  static V load(const T* p, int64_t n) { return _mm512_maskz_loadu_pd(lanes(n), p); }
  static void store(T* p, V v) { _mm512_storeu_pd(p, v); }
  static void store(T* p, V v, int64_t n) { _mm512_mask_storeu_pd(p, lanes(n), v); }
  static M valid(const uint8_t* m, int64_t n) {
    const __m128i b = _mm_maskz_loadu_epi8(__mmask16(lanes(n)), m);
    return M(_mm_test_epi8_mask(b, b));
  }
  static M both(M a, M b) { return M(a & b); }
  static int64_t count(M m) { return __builtin_popcount(m); }
  static V select(M m, V v) { return _mm512_maskz_mov_pd(m, v); }
  static V add(V a, V b) { return _mm512_add_pd(a, b); }
  static V sub(V a, V b) { return _mm512_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_pd(a, b, c); }
  static V abs(V a) { return _mm512_abs_pd(a); }
  static V sgn(V a) {
    const M gt = _mm512_cmp_pd_mask(a, zero(), _CMP_GT_OQ);
    const M lt = _mm512_cmp_pd_mask(a, zero(), _CMP_LT_OQ);
    return _mm512_mask_mov_pd(_mm512_maskz_mov_pd(gt, set1(1.0)), lt, set1(-1.0));
  }
  static V clamp(V x, T lo, T hi) { return _mm512_min_pd(set1(hi), _mm512_max_pd(set1(lo), x)); }
  static V round(V x) { return _mm512_roundscale_pd(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V ldexp(V p, V n) { return _mm512_scalef_pd(p, n); }
  struct Acc {
    __m512d a;
  };
  static Acc acc_zero() { return {_mm512_setzero_pd()}; }
  static void acc_add(Acc& a, V v) { a.a = _mm512_add_pd(a.a, v); }
  static double acc_sum(const Acc& a) {
    alignas(64) double l[8];
    _mm512_store_pd(l, a.a);
    double s = 0;
    for (int i = 0; i < 8; ++i) s += l[i];
    return s;
  }
};

#elif ES_SIMD_LEVEL == 1

template <>
struct Simd<float> {
  using T = float;
  using V = __m256;
  using M = __m256;  // all-ones lanes
  static constexpr int64_t N = 8;
  static M lanes(int64_t n) {
    const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    return _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(int(n < N ? n : N)), iota));
  }
  static V zero() { return _mm256_setzero_ps(); }
  static V set1(T x) { return _mm256_set1_ps(x); }
  static V load(const T* p) { return _mm256_loadu_ps(p); }
  static V load(const T* p, int64_t n) { return _mm256_maskload_ps(p, _mm256_castps_si256(lanes(n))); }
  static void store(T* p, V v) { _mm256_storeu_ps(p, v); }
  static void store(T* p, V v, int64_t n) { _mm256_maskstore_ps(p, _mm256_castps_si256(lanes(n)), v); }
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
  static M both(M a, M b) { return _mm256_and_ps(a, b); }
  static int64_t count(M m) { return __builtin_popcount(unsigned(_mm256_movemask_ps(m))); }
  static V select(M m, V v) { return _mm256_and_ps(m, v); }
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static V abs(V a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
  static V sgn(V a) {
    const V gt = _mm256_cmp_ps(a, zero(), _CMP_GT_OQ);
    const V lt = _mm256_cmp_ps(a, zero(), _CMP_LT_OQ);
    return _mm256_or_ps(_mm256_and_ps(gt, set1(1.0f)), _mm256_and_ps(lt, set1(-1.0f)));
  }
  static V clamp(V x, T lo, T hi) { return _mm256_min_ps(set1(hi), _mm256_max_ps(set1(lo), x)); }
  static V round(V x) { return _mm256_round_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  // p * 2^n in two exact power-of-two steps, so that 2^(n/2) stays a normal float
  // and a denormal result is rounded once. (A NaN n gives garbage scales, but p is
  // then NaN too.)
  static V ldexp(V p, V n) {
    const __m256i ni = _mm256_cvtps_epi32(n);
    const __m256i k1 = _mm256_srai_epi32(ni, 1);
    const __m256i k2 = _mm256_sub_epi32(ni, k1);
    const __m256i bias = _mm256_set1_epi32(127);
    const V s1 = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k1, bias), 23));
    const V s2 = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k2, bias), 23));
    return _mm256_mul_ps(_mm256_mul_ps(p, s1), s2);
  }
  struct Acc {
    __m256d lo, hi;
  };
  static Acc acc_zero() { return {_mm256_setzero_pd(), _mm256_setzero_pd()}; }
  static void acc_add(Acc& a, V v) {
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
};

template <>
struct Simd<double> {
  using T = double;
  using V = __m256d;
  using M = __m256d;
  static constexpr int64_t N = 4;
  static M lanes(int64_t n) {
    const __m256i iota = _mm256_setr_epi64x(0, 1, 2, 3);
    return _mm256_castsi256_pd(_mm256_cmpgt_epi64(_mm256_set1_epi64x(n < N ? n : N), iota));
  }
  static V zero() { return _mm256_setzero_pd(); }
  static V set1(T x) { return _mm256_set1_pd(x); }
  static V load(const T* p) { return _mm256_loadu_pd(p); }
  static V load(const T* p, int64_t n) { return _mm256_maskload_pd(p, _mm256_castpd_si256(lanes(n))); }
  static void store(T* p, V v) { _mm256_storeu_pd(p, v); }
  static void store(T* p, V v, int64_t n) { _mm256_maskstore_pd(p, _mm256_castpd_si256(lanes(n)), v); }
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
  static M both(M a, M b) { return _mm256_and_pd(a, b); }
  static int64_t count(M m) { return __builtin_popcount(unsigned(_mm256_movemask_pd(m))); }
  static V select(M m, V v) { return _mm256_and_pd(m, v); }
  static V add(V a, V b) { return _mm256_add_pd(a, b); }
  static V sub(V a, V b) { return _mm256_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm256_mul_pd(a, b); }
  static V fmadd(V a, V b, V c) { return _mm256_fmadd_pd(a, b, c); }
  static V abs(V a) { return _mm256_andnot_pd(_mm256_set1_pd(-0.0), a); }
  static V sgn(V a) {
    const V gt = _mm256_cmp_pd(a, zero(), _CMP_GT_OQ);
    const V lt = _mm256_cmp_pd(a, zero(), _CMP_LT_OQ);
    return _mm256_or_pd(_mm256_and_pd(gt, set1(1.0)), _mm256_and_pd(lt, set1(-1.0)));
  }
  static V clamp(V x, T lo, T hi) { return _mm256_min_pd(set1(hi), _mm256_max_pd(set1(lo), x)); }
  static V round(V x) { return _mm256_round_pd(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
  static V ldexp(V p, V n) {
    const __m128i ni = _mm256_cvtpd_epi32(n);
    const __m128i k1 = _mm_srai_epi32(ni, 1);
    const __m128i k2 = _mm_sub_epi32(ni, k1);
    const __m256i bias = _mm256_set1_epi64x(1023);
    const V s1 = _mm256_castsi256_pd(
        _mm256_slli_epi64(_mm256_add_epi64(_mm256_cvtepi32_epi64(k1), bias), 52));
    const V s2 = _mm256_castsi256_pd(
        _mm256_slli_epi64(_mm256_add_epi64(_mm256_cvtepi32_epi64(k2), bias), 52));
    return _mm256_mul_pd(_mm256_mul_pd(p, s1), s2);
  }
  struct Acc {
    __m256d a;
  };
  static Acc acc_zero() { return {_mm256_setzero_pd()}; }
  static void acc_add(Acc& a, V v) { a.a = _mm256_add_pd(a.a, v); }
  static double acc_sum(const Acc& a) {
    alignas(32) double l[4];
    _mm256_store_pd(l, a.a);
    return ((l[0] + l[1]) + l[2]) + l[3];
  }
};

#else  // ES_SIMD_LEVEL == 0: 16-byte GCC/Clang vector extensions (SSE2 on x86-64)

// Per element type: the lane type, its same-width integer, and the bit layout.
template <class T>
struct Lanes;
template <>
struct Lanes<float> {
  typedef float V __attribute__((vector_size(16)));
  typedef int32_t M __attribute__((vector_size(16)));  // -1 / 0 lanes
  using I = int32_t;
  static constexpr int mant = 23, bias = 127;
  static constexpr float shifter = 12582912.0f;  // 1.5 * 2^23: x + s - s rounds x
};
template <>
struct Lanes<double> {
  typedef double V __attribute__((vector_size(16)));
  typedef int64_t M __attribute__((vector_size(16)));
  using I = int64_t;
  static constexpr int mant = 52, bias = 1023;
  static constexpr double shifter = 6755399441055744.0;  // 1.5 * 2^52
};

template <class TT>
struct VecExt {
  using T = TT;
  using L = Lanes<T>;
  using V = typename L::V;
  using M = typename L::M;
  using I = typename L::I;
  static constexpr int64_t N = 16 / sizeof(T);
  static M lanes(int64_t n) {
    M iota{};
    for (int64_t i = 0; i < N; ++i) iota[i] = I(i);
    return iota < I(n < N ? n : N);
  }
  static V zero() { return V{}; }
  static V set1(T x) {  // (not V{} + x: +0 + -0 is +0, and -0 is the sign mask)
    V v;
    for (int64_t i = 0; i < N; ++i) v[i] = x;
    return v;
  }
  static V load(const T* p) {
    V v;
    __builtin_memcpy(&v, p, sizeof(V));
    return v;
  }
  static V load(const T* p, int64_t n) {
    V v{};
    for (int64_t i = 0; i < n && i < N; ++i) v[i] = p[i];
    return v;
  }
  static void store(T* p, V v) { __builtin_memcpy(p, &v, sizeof(V)); }
  static void store(T* p, V v, int64_t n) {
    for (int64_t i = 0; i < n && i < N; ++i) p[i] = v[i];
  }
  static M valid(const uint8_t* m, int64_t n) {
    M r{};
    for (int64_t i = 0; i < n && i < N; ++i) r[i] = m[i] != 0 ? I(-1) : I(0);
    return r;
  }
  static M both(M a, M b) { return a & b; }
  static int64_t count(M m) {
    int64_t c = 0;
    for (int64_t i = 0; i < N; ++i) c += m[i] != 0;
    return c;
  }
  static V select(M m, V v) { return (V)((M)v & m); }
  static V add(V a, V b) { return a + b; }
  static V sub(V a, V b) { return a - b; }
  static V mul(V a, V b) { return a * b; }
  static V fmadd(V a, V b, V c) { return a * b + c; }  // no FMA on the baseline ISA
  static V abs(V a) { return (V)((M)a & ~(M)set1(T(-0.0))); }
  static V sgn(V a) {
    return (V)(((M)set1(T(1)) & (a > T(0))) | ((M)set1(T(-1)) & (a < T(0))));
  }
  static V clamp(V x, T lo, T hi) {  // comparisons with NaN are false: NaN passes
    x = x < lo ? set1(lo) : x;
    return x > hi ? set1(hi) : x;
  }
  static V round(V x) { return (x + L::shifter) - L::shifter; }  // |x| < 2^22 here
  // p * 2^n for integral n in two exact power-of-two steps (see the AVX2 path).
  static V ldexp(V p, V n) {
    n = n == n ? n : V{};  // never convert a NaN (p is NaN then anyway)
    const M ni = __builtin_convertvector(n, M);
    const M k1 = ni >> 1, k2 = ni - k1;
    const V s1 = (V)((k1 + L::bias) << L::mant), s2 = (V)((k2 + L::bias) << L::mant);
    return (p * s1) * s2;
  }
  struct Acc {
    double a[N];
  };
  static Acc acc_zero() { return Acc{}; }
  static void acc_add(Acc& acc, V v) {
    for (int64_t i = 0; i < N; ++i) acc.a[i] += double(v[i]);
  }
  static double acc_sum(const Acc& acc) {
    double s = 0;
    for (int64_t i = 0; i < N; ++i) s += acc.a[i];
    return s;
  }
};

template <>
struct Simd<float> : VecExt<float> {};
template <>
struct Simd<double> : VecExt<double> {};

#endif

// Number of nonzero bytes in p[0, n) (the valid pixels of a mask).
inline int64_t count_nonzero(const uint8_t* p, int64_t n) {
  int64_t c = 0, i = 0;
#if ES_SIMD_LEVEL == 2
  for (; i + 64 <= n; i += 64) {
    const __m512i b = _mm512_loadu_si512(p + i);
    c += __builtin_popcountll(_mm512_test_epi8_mask(b, b));
  }
#elif ES_SIMD_LEVEL == 1
  for (; i + 32 <= n; i += 32) {
    const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + i));
    const unsigned zero = unsigned(_mm256_movemask_epi8(_mm256_cmpeq_epi8(b, _mm256_setzero_si256())));
    c += 32 - __builtin_popcount(zero);
  }
#endif
  for (; i < n; ++i) c += p[i] != 0;
  return c;
}

// exp(x), x of any value: Cody-Waite reduction x = n ln2 + r with |r| <= ln2 / 2, a
// Taylor polynomial of degree 7 (float) or 13 (double) whose truncation error is
// under 0.1 ulp, and p(r) * 2^n. Below `lo` the result rounds to 0 (exact
// underflow, denormals on the way), above `hi` it is inf; NaN stays NaN.
template <class T>
struct ExpConsts;
template <>
struct ExpConsts<float> {
  static constexpr float lo = -110.0f, hi = 89.0f;
  static constexpr float log2e = 1.44269504088896341f;
  static constexpr float ln2_hi = 0.693359375f;  // 9 bits: n * ln2_hi is exact
  static constexpr float ln2_lo = -2.12194440e-4f;
  static constexpr int degree = 7;
};
template <>
struct ExpConsts<double> {
  static constexpr double lo = -760.0, hi = 710.0;
  static constexpr double log2e = 1.44269504088896338700e+00;
  static constexpr double ln2_hi = 6.93147180369123816490e-01;  // 33 bits
  static constexpr double ln2_lo = 1.90821492927058770002e-10;
  static constexpr int degree = 13;
};

// 1/k! for k = 0..D, correctly rounded doubles (k! is exact in double for k <= 18).
template <int D>
struct InvFactorials {
  double v[D + 1];
  constexpr InvFactorials() : v() {
    double f = 1.0;
    for (int k = 0; k <= D; ++k) {
      if (k > 1) f *= k;
      v[k] = 1.0 / f;
    }
  }
};

template <class S>
inline typename S::V vexp(typename S::V x) {
  using T = typename S::T;
  using V = typename S::V;
  using C = ExpConsts<T>;
  x = S::clamp(x, C::lo, C::hi);
  const V n = S::round(S::mul(x, S::set1(C::log2e)));
  V r = S::fmadd(n, S::set1(-C::ln2_hi), x);
  r = S::fmadd(n, S::set1(-C::ln2_lo), r);
  // Horner on 1/k!, from k = degree down to 0.
  static constexpr InvFactorials<C::degree> c{};
  V p = S::set1(T(c.v[C::degree]));
  for (int k = C::degree - 1; k >= 0; --k) p = S::fmadd(p, r, S::set1(T(c.v[k])));
  return S::ldexp(p, n);
}
