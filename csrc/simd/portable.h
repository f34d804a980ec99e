// Portable vector helpers: GCC/Clang vector extensions over 16 bytes (SSE2 on
// x86-64, NEON elsewhere), no intrinsics. Internal linkage, as in avx512.h.
#pragma once

#include <cstdint>
#include <cstring>

namespace edgestereo {
namespace simd {
namespace portable {
namespace {

// Register blocking of the correlation kernels (16 registers of 16 bytes on x86-64).
struct Tiles {
  static constexpr int fwd_tt = 12;
  // Columns per channels-in-lanes backward tile, with 1 or 2 channel vectors
  // (X CV accumulators + X CV window registers).
  static constexpr int lanes_x1 = 7, lanes_x2 = 3;
  // Largest band (D) run without the diagonals (see correlation1d/kernel_impl.h).
  static constexpr int64_t narrow_fwd = 1 << 30;
};

inline void stream_fence() {}

template <class T>
struct Vec {
  typedef T R __attribute__((vector_size(16)));
  static constexpr int N = 16 / sizeof(T);
  static R zero() { return R{}; }
  static R set1(T v) { return R{} + v; }
  static R load(const T* p) { return loadu(p); }
  static R loadu(const T* p) {
    R v;
    std::memcpy(&v, p, sizeof(R));
    return v;
  }
  static void store(T* p, R v) { storeu(p, v); }
  static void storeu(T* p, R v) { std::memcpy(p, &v, sizeof(R)); }
  static void stream(T* p, R v) { storeu(p, v); }
  static R fmadd(R a, R b, R c) { return a * b + c; }
  static R add(R a, R b) { return a + b; }
  static R mul(R a, R b) { return a * b; }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    R v{};
    for (int l = lo; l < hi; ++l) v[l] = base[first + l];
    return v;
  }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    for (int l = lo; l < hi; ++l) base[first + l] = v[l];
  }
  static R keep(R v, int lo, int hi) {
    for (int l = 0; l < N; ++l)
      if (l < lo || l >= hi) v[l] = T(0);
    return v;
  }
  static R bcast(const T* p) { return set1(*p); }
  struct I {
    int64_t stride;
  };
  static I index(int64_t stride) { return I{stride}; }
  static R gather(const T* base, I idx, int lo, int hi) {
    R v{};
    for (int l = lo; l < hi; ++l) v[l] = base[l * idx.stride];
    return v;
  }
  static void transpose(R* r) {
    R t[N];
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < N; ++j) t[j][i] = r[i][j];
    for (int i = 0; i < N; ++i) r[i] = t[i];
  }
};

}  // namespace
}  // namespace portable
}  // namespace simd
}  // namespace edgestereo
