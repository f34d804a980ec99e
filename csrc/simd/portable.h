// The portable backend: 16-byte GCC/Clang vector extensions, no intrinsics and no
// target pragma, so the compiler lowers them for the baseline ISA of the build: SSE2
// on x86-64; on aarch64 the 128-bit Advanced SIMD (NEON) registers that every aarch64
// CPU has (tests/aarch64.sh runs this path's tests there, under qemu). There is no
// NEON path with intrinsics: on aarch64 this backend is the only one. Included by
// simd.h only.
//
// Operations the baseline ISA lacks (gathers, variable permutes, masked memory
// access, SSE2's floor) are lane loops; the ops' tuning keeps them out of inner
// loops where that matters (see each op's tuning.h).
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

constexpr int kBytes = 16;
#if defined(__aarch64__)
constexpr int kRegisters = 32;
#else
constexpr int kRegisters = 16;
#endif

inline void stream_fence() {}

inline int64_t count_nonzero(const uint8_t* p, int64_t n) {
  int64_t c = 0;
  for (int64_t i = 0; i < n; ++i) c += p[i] != 0;
  return c;
}

// Per element type: the same-width integer lanes (masks, indices) and the bit layout.
template <class T>
struct Lanes;
template <>
struct Lanes<float> {
  typedef float R __attribute__((vector_size(16)));
  typedef int32_t M __attribute__((vector_size(16)));  // -1 / 0 lanes
  using I = int32_t;
  static constexpr int mant = 23, bias = 127;
  static constexpr float shifter = 12582912.0f;  // 1.5 * 2^23: x + s - s rounds x
};
template <>
struct Lanes<double> {
  typedef double R __attribute__((vector_size(16)));
  typedef int64_t M __attribute__((vector_size(16)));
  using I = int64_t;
  static constexpr int mant = 52, bias = 1023;
  static constexpr double shifter = 6755399441055744.0;  // 1.5 * 2^52
};

template <class TT>
struct Vec {
  using T = TT;
  using L = Lanes<T>;
  using R = typename L::R;
  using M = typename L::M;
  using I = typename L::I;
  struct GI {
    int64_t stride;
  };
  using PI = M;  // window positions
  static constexpr int N = 16 / sizeof(T);

  static R zero() { return R{}; }
  static R set1(T v) {  // (not R{} + v: +0 + -0 is +0, and -0 is the sign mask)
    R r;
    for (int l = 0; l < N; ++l) r[l] = v;
    return r;
  }
  static R iota() {
    R r;
    for (int l = 0; l < N; ++l) r[l] = T(l);
    return r;
  }

  static R load(const T* p) { return loadu(p); }
  static R loadu(const T* p) {
    R v;
    __builtin_memcpy(&v, p, sizeof(R));
    return v;
  }
  static R load_n(const T* p, int64_t n) {
    R v{};
    for (int64_t l = 0; l < n && l < N; ++l) v[l] = p[l];
    return v;
  }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    R v{};
    for (int l = lo; l < hi; ++l) v[l] = base[first + l];
    return v;
  }
  static void store(T* p, R v) { storeu(p, v); }
  static void storeu(T* p, R v) { __builtin_memcpy(p, &v, sizeof(R)); }
  static void store_n(T* p, R v, int64_t n) {
    for (int64_t l = 0; l < n && l < N; ++l) p[l] = v[l];
  }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    for (int l = lo; l < hi; ++l) base[first + l] = v[l];
  }
  static void stream(T* p, R v) { storeu(p, v); }
  static R bcast(const T* p) { return set1(*p); }

  static R add(R a, R b) { return a + b; }
  static R sub(R a, R b) { return a - b; }
  static R mul(R a, R b) { return a * b; }
  static R fmadd(R a, R b, R c) { return a * b + c; }  // no FMA on the x86-64 baseline
  // As the x86 instructions: the second operand when one is NaN.
  static R min(R a, R b) { return select(a < b, a, b); }
  static R max(R a, R b) { return select(a > b, a, b); }
  static R abs(R a) { return (R)((M)a & ~(M)set1(T(-0.0))); }
  static R floor(R a) {
    for (int l = 0; l < N; ++l) a[l] = floor1(a[l]);
    return a;
  }
  static R round(R x) { return (x + L::shifter) - L::shifter; }  // to nearest, |x| < 2^22
  static R sgn(R a) { return (R)(((M)set1(T(1)) & (a > T(0))) | ((M)set1(T(-1)) & (a < T(0)))); }
  // p * 2^n for integral n in two exact power-of-two steps (see the avx2 backend).
  static R ldexp(R p, R n) {
    n = select(n == n, n);  // never convert a NaN (p is NaN then anyway)
    const M ni = __builtin_convertvector(n, M);
    const M k1 = ni >> 1, k2 = ni - k1;
    const R s1 = (R)((k1 + L::bias) << L::mant), s2 = (R)((k2 + L::bias) << L::mant);
    return (p * s1) * s2;
  }

  static M lanes(int64_t n) {
    M iota{};
    for (int l = 0; l < N; ++l) iota[l] = I(l);
    return iota < I(n < N ? n : N);
  }
  static M bits(uint32_t m) {
    M r{};
    for (int l = 0; l < N; ++l) r[l] = (m >> l) & 1u ? I(-1) : I(0);
    return r;
  }
  static M lt(R a, R b) { return a < b; }
  static M le(R a, R b) { return a <= b; }
  static M gt(R a, R b) { return a > b; }
  static M ge(R a, R b) { return a >= b; }
  static M eq(R a, R b) { return a == b; }
  static M ne(R a, R b) { return a != b; }
  static M both(M a, M b) { return a & b; }
  static M either(M a, M b) { return a | b; }
  static bool any(M m) {
    for (int l = 0; l < N; ++l)
      if (m[l]) return true;
    return false;
  }
  static int64_t count(M m) {
    int64_t c = 0;
    for (int l = 0; l < N; ++l) c += m[l] != 0;
    return c;
  }
  static M valid(const uint8_t* m, int64_t n) {
    M r{};
    for (int64_t l = 0; l < n && l < N; ++l) r[l] = m[l] != 0 ? I(-1) : I(0);
    return r;
  }
  static R select(M m, R v) { return (R)((M)v & m); }
  static R select(M m, R a, R b) { return (R)(((M)a & m) | ((M)b & ~m)); }
  static R keep(R v, int lo, int hi) {
    for (int l = 0; l < N; ++l)
      if (l < lo || l >= hi) v[l] = T(0);
    return v;
  }

  static T reduce_min(M m, R v) {
    T r = __builtin_inf();
    for (int l = 0; l < N; ++l)
      if (m[l] && v[l] < r) r = v[l];
    return r;
  }
  static T reduce_max(M m, R v) {
    T r = -__builtin_inf();
    for (int l = 0; l < N; ++l)
      if (m[l] && v[l] > r) r = v[l];
    return r;
  }
  struct Acc {
    double a[N];
  };
  static Acc acc_zero() { return Acc{}; }
  static void acc_add(Acc& acc, R v) {
    for (int l = 0; l < N; ++l) acc.a[l] += double(v[l]);
  }
  static double acc_sum(const Acc& acc) {
    double s = 0;
    for (int l = 0; l < N; ++l) s += acc.a[l];
    return s;
  }

  static void transpose(R* r) {
    T a[N][N], col[N];
    for (int i = 0; i < N; ++i) __builtin_memcpy(a[i], &r[i], sizeof(R));
    for (int j = 0; j < N; ++j) {
      for (int i = 0; i < N; ++i) col[i] = a[i][j];
      __builtin_memcpy(&r[j], col, sizeof(R));
    }
  }

  static GI index(int64_t stride) { return GI{stride}; }
  static R gather(const T* base, GI idx, int lo, int hi) {
    R v{};
    for (int l = lo; l < hi; ++l) v[l] = base[l * idx.stride];
    return v;
  }

  static PI perm_index(const int* rel) {
    PI p;
    for (int l = 0; l < N; ++l) p[l] = I(rel[l]);
    return p;
  }
  static PI perm_index(const uint8_t* rel) {
    PI p;
    for (int l = 0; l < N; ++l) p[l] = I(rel[l]);
    return p;
  }
  static PI perm_index(R rel) { return __builtin_convertvector(rel, PI); }
  static R perm2(R lo, PI i, R hi) {
    R r;
    for (int l = 0; l < N; ++l) r[l] = i[l] < N ? lo[i[l] & (N - 1)] : hi[i[l] & (N - 1)];
    return r;
  }
  static R perm2z(M m, R lo, PI i, R hi) { return select(m, perm2(lo, i, hi)); }

  static void store_index(int64_t* p, R v) {
    for (int l = 0; l < N; ++l) p[l] = static_cast<int64_t>(v[l]);
  }

 private:
  static float floor1(float v) { return __builtin_floorf(v); }
  static double floor1(double v) { return __builtin_floor(v); }
};

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
