// Math built on the Vec interface only, the same for every path (included by simd.h
// after the backend).
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

// x clamped to [lo, hi]; a NaN x stays NaN (min/max return their second operand).
template <class V>
inline typename V::R clamp(typename V::R x, typename V::T lo, typename V::T hi) {
  return V::min(V::set1(hi), V::max(V::set1(lo), x));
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

template <class V>
inline typename V::R exp(typename V::R x) {
  using T = typename V::T;
  using R = typename V::R;
  using C = ExpConsts<T>;
  x = clamp<V>(x, C::lo, C::hi);
  const R n = V::round(V::mul(x, V::set1(C::log2e)));
  R r = V::fmadd(n, V::set1(-C::ln2_hi), x);
  r = V::fmadd(n, V::set1(-C::ln2_lo), r);
  // Horner on 1/k!, from k = degree down to 0.
  static constexpr InvFactorials<C::degree> c{};
  R p = V::set1(T(c.v[C::degree]));
  for (int k = C::degree - 1; k >= 0; --k) p = V::fmadd(p, r, V::set1(T(c.v[k])));
  return V::ldexp(p, n);
}

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
