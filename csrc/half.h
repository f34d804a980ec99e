// The 16-bit storage types of the kernels: bfloat16 and float16 as their bit patterns
// (torch's BFloat16 / Half memory layout) and their scalar conversions to and from
// float32: exact widening, rounding to nearest even. The kernels convert on load,
// compute and accumulate in float32, and round each result once on store
// (csrc/simd/convert.h has the vector forms). Torch-free, like kernel.h; included
// before any target pragma, so compiled for the baseline ISA in every file.
#pragma once

#include <cstdint>

namespace edgestereo {

struct bf16 {
  uint16_t bits;
};
struct fp16 {
  uint16_t bits;
};
static_assert(sizeof(bf16) == 2 && sizeof(fp16) == 2, "16-bit storage");

// The type a storage type S is computed in: float for the 16-bit types, else S.
template <class S>
struct Compute {
  using type = S;
};
template <>
struct Compute<bf16> {
  using type = float;
};
template <>
struct Compute<fp16> {
  using type = float;
};
template <class S>
using compute_t = typename Compute<S>::type;

// Scalar conversions (the vector paths, csrc/simd/convert.h, give the same bits).
inline uint32_t float_bits(float f) {
  uint32_t u;
  __builtin_memcpy(&u, &f, 4);
  return u;
}
inline float bits_float(uint32_t u) {
  float f;
  __builtin_memcpy(&f, &u, 4);
  return f;
}

inline float bf16_to_float(bf16 h) { return bits_float(uint32_t(h.bits) << 16); }
// Exact: normal halves by exponent rebias, subnormals renormalised through one exact
// float subtraction, inf/NaN by the maximal exponent.
inline float fp16_to_float(fp16 h) {
  const uint32_t em = uint32_t(h.bits & 0x7fff) << 13;  // exponent and mantissa, float-aligned
  const uint32_t exp = em & (0x1fu << 23);
  uint32_t u = em + ((127u - 15u) << 23);
  if (exp == (0x1fu << 23)) {
    u += (128u - 16u) << 23;  // inf / NaN: exponent 255
  } else if (exp == 0) {      // zero / subnormal: m * 2^-24 = (2^-14 + m * 2^-24) - 2^-14
    u = float_bits(bits_float(u + (1u << 23)) - bits_float(113u << 23));
  }
  return bits_float(u | (uint32_t(h.bits & 0x8000) << 16));
}

// Rounded to nearest even; NaN -> 0x7fc0 (as c10::BFloat16).
inline bf16 float_to_bf16(float v) {
  if (v != v) return bf16{0x7fc0};
  const uint32_t u = float_bits(v);
  return bf16{uint16_t((u + 0x7fffu + ((u >> 16) & 1u)) >> 16)};
}
// Rounded to nearest even (as c10::Half and F16C's vcvtps2ph): |v| from 65520 up is
// inf, NaN a quiet NaN. Normal results by adding the rounding increment to the
// float's bits (a carry into the exponent is the right result, up to inf); subnormal
// ones by one float addition that aligns the 10 mantissa bits at the bottom (the FPU
// rounds it to nearest even).
inline fp16 float_to_fp16(float v) {
  uint32_t u = float_bits(v);
  const uint32_t sign = (u >> 16) & 0x8000u;
  u &= 0x7fffffffu;
  uint32_t h;
  if (u >= (143u << 23)) {  // |v| >= 2^16 (or inf, NaN): inf, or a quiet NaN
    h = u > (255u << 23) ? 0x7e00u : 0x7c00u;
  } else if (u < (113u << 23)) {  // |v| < 2^-14: subnormal or zero
    const uint32_t magic = 126u << 23;  // 0.5: the half ulp 2^-24 is its float ulp
    h = float_bits(bits_float(u) + bits_float(magic)) - magic;
  } else {
    h = (u + ((15u - 127u) << 23) + 0xfffu + ((u >> 13) & 1u)) >> 13;
  }
  return fp16{uint16_t(h | sign)};
}

// Any storage type to / from its compute type (the identity for float and double).
inline float to_compute(float v) { return v; }
inline double to_compute(double v) { return v; }
inline float to_compute(bf16 h) { return bf16_to_float(h); }
inline float to_compute(fp16 h) { return fp16_to_float(h); }
template <class S>
inline S from_compute(compute_t<S> v);
template <>
inline float from_compute<float>(float v) { return v; }
template <>
inline double from_compute<double>(double v) { return v; }
template <>
inline bf16 from_compute<bf16>(float v) { return float_to_bf16(v); }
template <>
inline fp16 from_compute<fp16>(float v) { return float_to_fp16(v); }

// An op's kernel table's entry for storage type S (every op's Kernels names them
// forward_f32, forward_f64, forward_bf16, forward_f16, and backward_* alike).
template <class K>
auto forward_of(const K& k, float) { return k.forward_f32; }
template <class K>
auto forward_of(const K& k, double) { return k.forward_f64; }
template <class K>
auto forward_of(const K& k, bf16) { return k.forward_bf16; }
template <class K>
auto forward_of(const K& k, fp16) { return k.forward_f16; }
template <class K>
auto backward_of(const K& k, float) { return k.backward_f32; }
template <class K>
auto backward_of(const K& k, double) { return k.backward_f64; }
template <class K>
auto backward_of(const K& k, bf16) { return k.backward_bf16; }
template <class K>
auto backward_of(const K& k, fp16) { return k.backward_f16; }

}  // namespace edgestereo
