// The neon backend: 16-byte Advanced SIMD vectors of AArch64 (32 vector registers),
// with FMA, directed rounding and a two-register byte table lookup (tbl) that the
// x86-64 baseline lacks. Included by simd.h only, after <arm_neon.h>; NEON is part of
// every AArch64 CPU, so no target pragma.
//
// - partial loads and stores (load_n, load_part, store_n, store_part) are plain
//   loads and stores of the lanes in range (AArch64 has no masked memory access), so
//   memory outside the range is never touched;
// - no gather instruction: gathers are lane loops (the ops keep them out of the hot
//   loops on such paths: the generic tuning of csrc/correlation1d/tuning.h);
// - the two-source permute is one tbl over the pair of registers (32 bytes);
// - no non-temporal store intrinsic: stream() is an ordinary store.
// The semantics are those of the x86 backends where they differ from the NEON
// instructions: min/max return their second operand when one is NaN (NEON's fmin/fmax
// would return NaN), comparisons are ordered except ne.
#pragma once

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {

constexpr int kBytes = 16;
constexpr int kRegisters = 32;

inline void stream_fence() {}

// Nonzero bytes in p[0, n).
inline int64_t count_nonzero(const uint8_t* p, int64_t n) {
  int64_t c = 0, i = 0;
  for (; i + 16 <= n; i += 16) c += vaddvq_u8(vminq_u8(vld1q_u8(p + i), vdupq_n_u8(1)));
  for (; i < n; ++i) c += p[i] != 0;
  return c;
}

// Byte indices for a two-register tbl from element indices: element k of E bytes ->
// bytes E k .. E k + E - 1 (k taken modulo the 2N-element window, as the x86 permutes
// use the low index bits only).
inline uint8x16_t table_bytes32(uint32x4_t k) {
  const uint32x4_t first = vshlq_n_u32(vandq_u32(k, vdupq_n_u32(7)), 2);
  const uint8x16_t spread = {0, 0, 0, 0, 4, 4, 4, 4, 8, 8, 8, 8, 12, 12, 12, 12};
  const uint8x16_t offset = {0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3};
  return vaddq_u8(vqtbl1q_u8(vreinterpretq_u8_u32(first), spread), offset);
}
inline uint8x16_t table_bytes64(uint64x2_t k) {
  const uint64x2_t first = vshlq_n_u64(vandq_u64(k, vdupq_n_u64(3)), 3);
  const uint8x16_t spread = {0, 0, 0, 0, 0, 0, 0, 0, 8, 8, 8, 8, 8, 8, 8, 8};
  const uint8x16_t offset = {0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 2, 3, 4, 5, 6, 7};
  return vaddq_u8(vqtbl1q_u8(vreinterpretq_u8_u64(first), spread), offset);
}

template <class T>
struct Vec;

template <>
struct Vec<float> {
  using T = float;
  using R = float32x4_t;
  using M = uint32x4_t;  // lane mask: all-ones lanes
  struct GI {
    int64_t stride;
  };
  using PI = uint8x16_t;  // tbl byte indices into the 32-byte window (lo, hi)
  static constexpr int N = 4;

  static R zero() { return vdupq_n_f32(0.0f); }
  static R set1(T v) { return vdupq_n_f32(v); }
  static R iota() { return R{0, 1, 2, 3}; }

  static R load(const T* p) { return vld1q_f32(p); }
  static R loadu(const T* p) { return vld1q_f32(p); }
  // Lanes [0, n) from p, the others 0; reads p[0, n) only.
  static R load_n(const T* p, int64_t n) {
    if (n >= N) return vld1q_f32(p);
    R v = zero();
    if (n >= 2) {
      v = vcombine_f32(vld1_f32(p), vdup_n_f32(0.0f));
      if (n == 3) v = vld1q_lane_f32(p + 2, v, 2);
    } else if (n == 1) {
      v = vld1q_lane_f32(p, v, 0);
    }
    return v;
  }
  // Lanes l in [lo, hi) get base[first + l], the others 0; reads only those.
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    float t[N] = {0, 0, 0, 0};
    for (int l = lo; l < hi; ++l) t[l] = base[first + l];
    return vld1q_f32(t);
  }
  static void store(T* p, R v) { vst1q_f32(p, v); }
  static void storeu(T* p, R v) { vst1q_f32(p, v); }
  // Writes p[0, n) only.
  static void store_n(T* p, R v, int64_t n) {
    if (n >= N) {
      vst1q_f32(p, v);
      return;
    }
    if (n >= 2) {
      vst1_f32(p, vget_low_f32(v));
      if (n == 3) vst1q_lane_f32(p + 2, v, 2);
    } else if (n == 1) {
      vst1q_lane_f32(p, v, 0);
    }
  }
  // Writes base[first + l] for l in [lo, hi) only.
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    float t[N];
    vst1q_f32(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  static void stream(T* p, R v) { vst1q_f32(p, v); }
  static R bcast(const T* p) { return vld1q_dup_f32(p); }

  static R add(R a, R b) { return vaddq_f32(a, b); }
  static R sub(R a, R b) { return vsubq_f32(a, b); }
  static R mul(R a, R b) { return vmulq_f32(a, b); }
  static R fmadd(R a, R b, R c) { return vfmaq_f32(c, a, b); }
  static R min(R a, R b) { return vbslq_f32(vcltq_f32(a, b), a, b); }
  static R max(R a, R b) { return vbslq_f32(vcgtq_f32(a, b), a, b); }
  static R abs(R a) { return vabsq_f32(a); }
  static R floor(R a) { return vrndmq_f32(a); }
  static R round(R a) { return vrndnq_f32(a); }  // to nearest even, as the x86 paths
  // As torch.sign: 0 at 0 and at NaN.
  static R sgn(R a) {
    const uint32x4_t pos = vandq_u32(gt(a, zero()), vreinterpretq_u32_f32(set1(1.0f)));
    const uint32x4_t neg = vandq_u32(lt(a, zero()), vreinterpretq_u32_f32(set1(-1.0f)));
    return vreinterpretq_f32_u32(vorrq_u32(pos, neg));
  }
  // p * 2^n for integral n in two exact power-of-two steps (see the avx2 backend).
  static R ldexp(R p, R n) {
    const int32x4_t ni = vcvtnq_s32_f32(n);  // NaN -> 0 (p is NaN then anyway)
    const int32x4_t k1 = vshrq_n_s32(ni, 1), k2 = vsubq_s32(ni, k1);
    const int32x4_t bias = vdupq_n_s32(127);
    const R s1 = vreinterpretq_f32_s32(vshlq_n_s32(vaddq_s32(k1, bias), 23));
    const R s2 = vreinterpretq_f32_s32(vshlq_n_s32(vaddq_s32(k2, bias), 23));
    return vmulq_f32(vmulq_f32(p, s1), s2);
  }

  static M lanes(int64_t n) {
    const uint32x4_t iota = {0, 1, 2, 3};
    return vcltq_u32(iota, vdupq_n_u32(uint32_t(n < N ? (n < 0 ? 0 : n) : N)));
  }
  static M bits(uint32_t m) {  // lane l where bit l is set
    const uint32x4_t b = {1, 2, 4, 8};
    return vtstq_u32(vdupq_n_u32(m), b);
  }
  static M lt(R a, R b) { return vcltq_f32(a, b); }
  static M le(R a, R b) { return vcleq_f32(a, b); }
  static M gt(R a, R b) { return vcgtq_f32(a, b); }
  static M ge(R a, R b) { return vcgeq_f32(a, b); }
  static M eq(R a, R b) { return vceqq_f32(a, b); }
  static M ne(R a, R b) { return vmvnq_u32(vceqq_f32(a, b)); }  // true for NaN
  static M both(M a, M b) { return vandq_u32(a, b); }
  static M either(M a, M b) { return vorrq_u32(a, b); }
  static bool any(M m) { return vmaxvq_u32(m) != 0; }
  static int64_t count(M m) { return vaddvq_u32(vshrq_n_u32(m, 31)); }
  // Lanes whose mask byte m[l] is nonzero, l < n only.
  static M valid(const uint8_t* m, int64_t n) {
    uint32_t bytes = 0;
    if (n >= N) {
      __builtin_memcpy(&bytes, m, 4);
    } else {
      for (int64_t i = 0; i < n; ++i) bytes |= uint32_t(m[i]) << (8 * i);
    }
    const uint16x8_t w = vmovl_u8(vcreate_u8(bytes));
    const uint32x4_t w32 = vmovl_u16(vget_low_u16(w));
    return vtstq_u32(w32, w32);
  }
  static R select(M m, R v) { return vreinterpretq_f32_u32(vandq_u32(m, vreinterpretq_u32_f32(v))); }
  static R select(M m, R a, R b) { return vbslq_f32(m, a, b); }
  static R keep(R v, int lo, int hi) {
    const int32x4_t iota = {0, 1, 2, 3};
    const uint32x4_t in = vandq_u32(vcgeq_s32(iota, vdupq_n_s32(lo)), vcltq_s32(iota, vdupq_n_s32(hi)));
    return select(in, v);
  }

  // Smallest / largest of the lanes in m (m not empty).
  static T reduce_min(M m, R v) { return vminvq_f32(vbslq_f32(m, v, set1(__builtin_inff()))); }
  static T reduce_max(M m, R v) { return vmaxvq_f32(vbslq_f32(m, v, set1(-__builtin_inff()))); }
  // A float sum accumulated in double lanes (lanes 0, 1 in lo; 2, 3 in hi).
  struct Acc {
    float64x2_t lo, hi;
  };
  static Acc acc_zero() { return {vdupq_n_f64(0.0), vdupq_n_f64(0.0)}; }
  static void acc_add(Acc& a, R v) {
    a.lo = vaddq_f64(a.lo, vcvt_f64_f32(vget_low_f32(v)));
    a.hi = vaddq_f64(a.hi, vcvt_high_f64_f32(v));
  }
  static double acc_sum(const Acc& a) {
    return ((vgetq_lane_f64(a.lo, 0) + vgetq_lane_f64(a.lo, 1)) + vgetq_lane_f64(a.hi, 0)) +
           vgetq_lane_f64(a.hi, 1);
  }

  // In-place 4 x 4 transpose: r[i] lane j -> r[j] lane i.
  static void transpose(R* r) {
    const R t0 = vtrn1q_f32(r[0], r[1]), t1 = vtrn2q_f32(r[0], r[1]);
    const R t2 = vtrn1q_f32(r[2], r[3]), t3 = vtrn2q_f32(r[2], r[3]);
    r[0] = vreinterpretq_f32_f64(vtrn1q_f64(vreinterpretq_f64_f32(t0), vreinterpretq_f64_f32(t2)));
    r[1] = vreinterpretq_f32_f64(vtrn1q_f64(vreinterpretq_f64_f32(t1), vreinterpretq_f64_f32(t3)));
    r[2] = vreinterpretq_f32_f64(vtrn2q_f64(vreinterpretq_f64_f32(t0), vreinterpretq_f64_f32(t2)));
    r[3] = vreinterpretq_f32_f64(vtrn2q_f64(vreinterpretq_f64_f32(t1), vreinterpretq_f64_f32(t3)));
  }

  // Gathers: lane l reads base[l * stride], lanes outside [lo, hi) are 0 (not read).
  static GI index(int64_t stride) { return GI{stride}; }
  static R gather(const T* base, GI idx, int lo, int hi) {
    float t[N] = {0, 0, 0, 0};
    for (int l = lo; l < hi; ++l) t[l] = base[l * idx.stride];
    return vld1q_f32(t);
  }

  // Two-source permutes over the window of 2N elements (lo, hi): lane l gets window
  // element idx[l]; the index from ints, bytes or the integral values of a vector.
  static PI perm_index(const int* rel) {
    return table_bytes32(vreinterpretq_u32_s32(vld1q_s32(rel)));
  }
  static PI perm_index(const uint8_t* rel) {
    uint32_t four;
    __builtin_memcpy(&four, rel, 4);
    return table_bytes32(vmovl_u16(vget_low_u16(vmovl_u8(vcreate_u8(four)))));
  }
  static PI perm_index(R rel) { return table_bytes32(vreinterpretq_u32_s32(vcvtq_s32_f32(rel))); }
  static R perm2(R lo, PI i, R hi) {
    const uint8x16x2_t window = {{vreinterpretq_u8_f32(lo), vreinterpretq_u8_f32(hi)}};
    return vreinterpretq_f32_u8(vqtbl2q_u8(window, i));
  }
  static R perm2z(M m, R lo, PI i, R hi) { return select(m, perm2(lo, i, hi)); }

  // Stores the (integral) lanes of v as int64 at p[0, N).
  static void store_index(int64_t* p, R v) {
    const int32x4_t i = vcvtq_s32_f32(v);
    vst1q_s64(p, vmovl_s32(vget_low_s32(i)));
    vst1q_s64(p + 2, vmovl_high_s32(i));
  }
};

template <>
struct Vec<double> {
  using T = double;
  using R = float64x2_t;
  using M = uint64x2_t;
  struct GI {
    int64_t stride;
  };
  using PI = uint8x16_t;
  static constexpr int N = 2;

  static R zero() { return vdupq_n_f64(0.0); }
  static R set1(T v) { return vdupq_n_f64(v); }
  static R iota() { return R{0, 1}; }

  static R load(const T* p) { return vld1q_f64(p); }
  static R loadu(const T* p) { return vld1q_f64(p); }
  static R load_n(const T* p, int64_t n) {
    if (n >= N) return vld1q_f64(p);
    return n == 1 ? vld1q_lane_f64(p, zero(), 0) : zero();
  }
  static R load_part(const T* base, int64_t first, int lo, int hi) {
    double t[N] = {0, 0};
    for (int l = lo; l < hi; ++l) t[l] = base[first + l];
    return vld1q_f64(t);
  }
  static void store(T* p, R v) { vst1q_f64(p, v); }
  static void storeu(T* p, R v) { vst1q_f64(p, v); }
  static void store_n(T* p, R v, int64_t n) {
    if (n >= N) {
      vst1q_f64(p, v);
    } else if (n == 1) {
      vst1q_lane_f64(p, v, 0);
    }
  }
  static void store_part(T* base, int64_t first, R v, int lo, int hi) {
    double t[N];
    vst1q_f64(t, v);
    for (int l = lo; l < hi; ++l) base[first + l] = t[l];
  }
  static void stream(T* p, R v) { vst1q_f64(p, v); }
  static R bcast(const T* p) { return vld1q_dup_f64(p); }

  static R add(R a, R b) { return vaddq_f64(a, b); }
  static R sub(R a, R b) { return vsubq_f64(a, b); }
  static R mul(R a, R b) { return vmulq_f64(a, b); }
  static R fmadd(R a, R b, R c) { return vfmaq_f64(c, a, b); }
  static R min(R a, R b) { return vbslq_f64(vcltq_f64(a, b), a, b); }
  static R max(R a, R b) { return vbslq_f64(vcgtq_f64(a, b), a, b); }
  static R abs(R a) { return vabsq_f64(a); }
  static R floor(R a) { return vrndmq_f64(a); }
  static R round(R a) { return vrndnq_f64(a); }
  static R sgn(R a) {
    const uint64x2_t pos = vandq_u64(gt(a, zero()), vreinterpretq_u64_f64(set1(1.0)));
    const uint64x2_t neg = vandq_u64(lt(a, zero()), vreinterpretq_u64_f64(set1(-1.0)));
    return vreinterpretq_f64_u64(vorrq_u64(pos, neg));
  }
  static R ldexp(R p, R n) {
    const int64x2_t ni = vcvtnq_s64_f64(n);
    const int64x2_t k1 = vshrq_n_s64(ni, 1), k2 = vsubq_s64(ni, k1);
    const int64x2_t bias = vdupq_n_s64(1023);
    const R s1 = vreinterpretq_f64_s64(vshlq_n_s64(vaddq_s64(k1, bias), 52));
    const R s2 = vreinterpretq_f64_s64(vshlq_n_s64(vaddq_s64(k2, bias), 52));
    return vmulq_f64(vmulq_f64(p, s1), s2);
  }

  static M lanes(int64_t n) {
    const uint64x2_t iota = {0, 1};
    return vcltq_u64(iota, vdupq_n_u64(uint64_t(n < N ? (n < 0 ? 0 : n) : N)));
  }
  static M bits(uint32_t m) {
    const uint64x2_t b = {1, 2};
    return vtstq_u64(vdupq_n_u64(m), b);
  }
  static M lt(R a, R b) { return vcltq_f64(a, b); }
  static M le(R a, R b) { return vcleq_f64(a, b); }
  static M gt(R a, R b) { return vcgtq_f64(a, b); }
  static M ge(R a, R b) { return vcgeq_f64(a, b); }
  static M eq(R a, R b) { return vceqq_f64(a, b); }
  static M ne(R a, R b) {
    return vreinterpretq_u64_u32(vmvnq_u32(vreinterpretq_u32_u64(vceqq_f64(a, b))));
  }
  static M both(M a, M b) { return vandq_u64(a, b); }
  static M either(M a, M b) { return vorrq_u64(a, b); }
  static bool any(M m) { return vmaxvq_u32(vreinterpretq_u32_u64(m)) != 0; }
  static int64_t count(M m) { return int64_t(vaddvq_u64(vshrq_n_u64(m, 63))); }
  static M valid(const uint8_t* m, int64_t n) {
    const uint64_t l0 = n > 0 && m[0] != 0 ? ~uint64_t(0) : 0;
    const uint64_t l1 = n > 1 && m[1] != 0 ? ~uint64_t(0) : 0;
    return M{l0, l1};
  }
  static R select(M m, R v) { return vreinterpretq_f64_u64(vandq_u64(m, vreinterpretq_u64_f64(v))); }
  static R select(M m, R a, R b) { return vbslq_f64(m, a, b); }
  static R keep(R v, int lo, int hi) {
    const M in = {0 >= lo && 0 < hi ? ~uint64_t(0) : 0, 1 >= lo && 1 < hi ? ~uint64_t(0) : 0};
    return select(in, v);
  }

  static T reduce_min(M m, R v) { return vminvq_f64(vbslq_f64(m, v, set1(__builtin_inf()))); }
  static T reduce_max(M m, R v) { return vmaxvq_f64(vbslq_f64(m, v, set1(-__builtin_inf()))); }
  struct Acc {
    float64x2_t a;
  };
  static Acc acc_zero() { return {vdupq_n_f64(0.0)}; }
  static void acc_add(Acc& a, R v) { a.a = vaddq_f64(a.a, v); }
  static double acc_sum(const Acc& a) { return vgetq_lane_f64(a.a, 0) + vgetq_lane_f64(a.a, 1); }

  static void transpose(R* r) {
    const R t0 = vtrn1q_f64(r[0], r[1]), t1 = vtrn2q_f64(r[0], r[1]);
    r[0] = t0;
    r[1] = t1;
  }

  static GI index(int64_t stride) { return GI{stride}; }
  static R gather(const T* base, GI idx, int lo, int hi) {
    double t[N] = {0, 0};
    for (int l = lo; l < hi; ++l) t[l] = base[l * idx.stride];
    return vld1q_f64(t);
  }

  static PI perm_index(const int* rel) {
    return table_bytes64(vmovl_u32(vreinterpret_u32_s32(vld1_s32(rel))));
  }
  static PI perm_index(const uint8_t* rel) { return table_bytes64(uint64x2_t{rel[0], rel[1]}); }
  static PI perm_index(R rel) { return table_bytes64(vreinterpretq_u64_s64(vcvtq_s64_f64(rel))); }
  static R perm2(R lo, PI i, R hi) {
    const uint8x16x2_t window = {{vreinterpretq_u8_f64(lo), vreinterpretq_u8_f64(hi)}};
    return vreinterpretq_f64_u8(vqtbl2q_u8(window, i));
  }
  static R perm2z(M m, R lo, PI i, R hi) { return select(m, perm2(lo, i, hi)); }

  static void store_index(int64_t* p, R v) { vst1q_s64(p, vcvtq_s64_f64(v)); }
};

}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
