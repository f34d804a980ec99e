// The disparity-warp algorithm, included once per ISA by kernel_<isa>.cpp inside an
// ISA-specific namespace (ES_ISA_NS), after that file's `#pragma GCC target`. The file
// also sets ES_WARP_SIMD (0 scalar, 2 AVX2+FMA, 3 AVX-512): g++ does not define
// __AVX2__ / __AVX512F__ for a target pragma, so the intrinsics are chosen by hand.
//
// Per row (b, y) the sampling plan (two tap indices and four coefficients per x) is
// computed once from the disparity and reused for every channel. The SIMD paths then
// cut the row into blocks of L outputs whose taps all fall in a window of 2L input
// elements (true wherever the disparity is smooth); there one forward block is two
// window loads, two two-source permutes and a multiply-add, and one backward block
// scatters its 2L contributions into the window with a few masked permutes ("rounds",
// precomputed per row) instead of 2L dependent read-modify-writes. Blocks that do not
// fit, and the row tail, run the scalar code.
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
void plan_row(const Shape& s, const T* disp, const Plan<T>& p, T* mask) {
  const int64_t W = s.W;
  const T last = T(W - 1);
  for (int64_t x = 0; x < W; ++x) {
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
    const int64_t x0 = static_cast<int64_t>(fl);  // in [-1, W - 1]
    const bool v0 = x0 >= 0, v1 = x0 + 1 < W;
    p.i0[x] = v0 ? x0 : 0;
    p.i1[x] = v1 ? x0 + 1 : W - 1;
    p.wa[x] = v0 ? T(1) - w : T(0);
    p.wb[x] = v1 ? w : T(0);
    // d out / d xs = F'[x0 + 1] - F'[x0] (F' zero outside), and xs = x - disparity.
    p.ga[x] = slope && v0 ? T(1) : T(0);
    p.gb[x] = slope && v1 ? T(-1) : T(0);
  }
}

template <class T>
inline void forward_range(const Plan<T>& p, const T* F, T* out, int64_t xb, int64_t xe) {
  for (int64_t x = xb; x < xe; ++x) out[x] = p.wa[x] * F[p.i0[x]] + p.wb[x] * F[p.i1[x]];
}

// gf: the row of grad_features (scatter), accd: the disparity-gradient accumulator.
template <class T>
inline void scatter_range(const Plan<T>& p, const T* g, T* gf, int64_t xb, int64_t xe) {
  for (int64_t x = xb; x < xe; ++x) {
    // Zero-weight taps are skipped, so whatever grad_out holds at a pixel that
    // samples nothing (even NaN) stays there.
    if (p.wa[x] != T(0)) gf[p.i0[x]] += p.wa[x] * g[x];
    if (p.wb[x] != T(0)) gf[p.i1[x]] += p.wb[x] * g[x];
  }
}

template <class T>
inline void slope_range(const Plan<T>& p, const T* F, const T* g, T* accd, int64_t xb,
                        int64_t xe) {
  for (int64_t x = xb; x < xe; ++x) accd[x] += g[x] * (p.ga[x] * F[p.i0[x]] + p.gb[x] * F[p.i1[x]]);
}

// ---------------------------------------------------------------------------
// SIMD traits: V::L lanes; a window of 2L elements is held in two registers (lo, hi)
// and indexed with window positions stored as bytes.
constexpr int kMaxRounds = 4;

template <int L>
struct Block {
  int64_t base;   // window start in the row (a multiple of L)
  int32_t avail;  // elements of the window inside the row, min(W - base, 2L)
  int8_t fits;    // every tap of the block's L samples lies in the window
  int8_t rounds;  // scatter rounds, or -1: scatter this block with the scalar code
  uint8_t rel0[L], rel1[L];        // window positions of taps i0, i1
  uint8_t idx[kMaxRounds][2][L];   // round r, window half h, lane: source (0..L-1: a, L..2L-1: b)
  uint32_t mask[kMaxRounds][2];    // positions that receive a contribution in that round
};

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
  static V add(V a, V b) { return _mm512_add_ps(a, b); }
  static V mul(V a, V b) { return _mm512_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_ps(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm512_cvtepu8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
  }
  static V perm2(V lo, I i, V hi) { return _mm512_permutex2var_ps(lo, i, hi); }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    return _mm512_maskz_permutex2var_ps(static_cast<__mmask16>(m), lo, i, hi);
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
  static V add(V a, V b) { return _mm512_add_pd(a, b); }
  static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static V fmadd(V a, V b, V c) { return _mm512_fmadd_pd(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm512_cvtepu8_epi64(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
  }
  static V perm2(V lo, I i, V hi) { return _mm512_permutex2var_pd(lo, i, hi); }
  static V perm2z(uint32_t m, V lo, I i, V hi) {
    return _mm512_maskz_permutex2var_pd(static_cast<__mmask8>(m), lo, i, hi);
  }
};
#elif ES_WARP_SIMD == 2
struct VecF {
  static constexpr int L = 8;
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
  static V add(V a, V b) { return _mm256_add_ps(a, b); }
  static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
  static V fmadd(V a, V b, V c) { return _mm256_fmadd_ps(a, b, c); }
  static I idx(const uint8_t* p) {
    return _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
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

// A lane matters if it reads a tap for the output or for either gradient.
template <class T>
inline bool matters(const Plan<T>& p, int64_t x) {
  return p.wa[x] != T(0) || p.wb[x] != T(0) || p.ga[x] != T(0) || p.gb[x] != T(0);
}

template <int L, class T>
void plan_blocks(const Plan<T>& p, int64_t W, Block<L>* blocks, int64_t nblk, bool rounds) {
  for (int64_t k = 0; k < nblk; ++k) {
    Block<L>& b = blocks[k];
    const int64_t x = k * L;
    int64_t lo = W, hi = -1;
    for (int l = 0; l < L; ++l) {
      if (!matters(p, x + l)) continue;
      lo = p.i0[x + l] < lo ? p.i0[x + l] : lo;
      hi = p.i1[x + l] > hi ? p.i1[x + l] : hi;
    }
    if (hi < 0) lo = hi = 0;  // nothing sampled: any window will do
    b.base = (lo / L) * L;
    b.avail = static_cast<int32_t>(W - b.base < 2 * L ? W - b.base : 2 * L);
    b.fits = hi - b.base < 2 * L;
    b.rounds = 0;
    if (!b.fits) continue;
    for (int l = 0; l < L; ++l) {
      const bool m = matters(p, x + l);
      b.rel0[l] = static_cast<uint8_t>(m ? p.i0[x + l] - b.base : 0);
      b.rel1[l] = static_cast<uint8_t>(m ? p.i1[x + l] - b.base : 0);
    }
    if (!rounds) continue;
    // Scatter plan: source v (a-taps 0..L-1, b-taps L..2L-1) adds to window position
    // pos(v); round r carries the r-th source (in order of v) of every position.
    std::memset(b.idx, 0, sizeof(b.idx));
    std::memset(b.mask, 0, sizeof(b.mask));
    uint8_t count[2 * L] = {};
    int n_rounds = 0;
    for (int v = 0; v < 2 * L && n_rounds >= 0; ++v) {
      const int l = v % L;
      const T weight = v < L ? p.wa[x + l] : p.wb[x + l];
      if (weight == T(0)) continue;
      const int pos = v < L ? b.rel0[l] : b.rel1[l];
      const int r = count[pos]++;
      if (r >= kMaxRounds) {
        n_rounds = -1;
        break;
      }
      b.idx[r][pos / L][pos % L] = static_cast<uint8_t>(v);
      b.mask[r][pos / L] |= 1u << (pos % L);
      n_rounds = r + 1 > n_rounds ? r + 1 : n_rounds;
    }
    b.rounds = static_cast<int8_t>(n_rounds);
  }
}

template <class V, int L>
inline void load_window(const typename V::T* F, const Block<L>& b, typename V::V& lo,
                        typename V::V& hi) {
  const typename V::T* w = F + b.base;
  if (b.avail == 2 * L) {
    lo = V::load(w);
    hi = V::load(w + L);
  } else if (b.avail > L) {
    lo = V::load(w);
    hi = V::load_n(w + L, b.avail - L);
  } else {
    lo = V::load_n(w, b.avail);
    hi = V::zero();
  }
}

// ---------------------------------------------------------------------------
// Scratch memory of one call: the plan, the backward accumulators, the blocks.
template <class T, int L>
struct Scratch {
  Plan<T> plan;
  T* accd;   // [W]
  T* gfrow;  // [W + 2L]: a window may reach past the row end
  Block<L>* blocks;
};

inline int64_t align64(int64_t n) { return (n + 63) & ~int64_t(63); }

// Lays out the scratch at `base` (or only sizes it, base == nullptr); returns bytes.
template <class T, int L>
int64_t carve(const Shape& s, bool backward, char* base, Scratch<T, L>* sc) {
  const int64_t W = s.W;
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
  sc->accd = backward ? reinterpret_cast<T*>(take(W * sizeof(T))) : nullptr;
  sc->gfrow = backward ? reinterpret_cast<T*>(take((W + 2 * L) * sizeof(T))) : nullptr;
  sc->blocks = L > 1 ? reinterpret_cast<Block<L>*>(take((W / L) * sizeof(Block<L>))) : nullptr;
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

// ---------------------------------------------------------------------------
template <class T>
void forward(const Shape& s, const Pointers<T>& p, void* scratch, int64_t begin, int64_t end) {
  using V = typename Simd<T>::type;
  constexpr int L = V::L;
  Scratch<T, L> sc;
  carve(s, false, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W;
  const int64_t nblk = L > 1 ? W / L : 0;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    plan_row(s, p.disparity + item * W, sc.plan, p.mask ? p.mask + item * W : nullptr);
    if constexpr (L > 1) plan_blocks<L>(sc.plan, W, sc.blocks, nblk, false);
    for (int64_t c = 0; c < C; ++c) {
      const int64_t off = ((b * C + c) * H + y) * W;
      const T* F = p.features + off;
      T* out = p.out + off;
      if constexpr (L > 1) {
        for (int64_t k = 0; k < nblk; ++k) {
          const Block<L>& blk = sc.blocks[k];
          const int64_t x = k * L;
          if (!blk.fits) {
            forward_range(sc.plan, F, out, x, x + L);
            continue;
          }
          typename V::V lo, hi;
          load_window<V>(F, blk, lo, hi);
          const typename V::V fa = V::perm2(lo, V::idx(blk.rel0), hi);
          const typename V::V fb = V::perm2(lo, V::idx(blk.rel1), hi);
          V::store(out + x, V::fmadd(V::load(sc.plan.wa + x), fa,
                                     V::mul(V::load(sc.plan.wb + x), fb)));
        }
      }
      forward_range(sc.plan, F, out, nblk * L, W);
    }
  }
}

template <class T>
void backward(const Shape& s, const Pointers<T>& p, void* scratch, int64_t begin, int64_t end) {
  using V = typename Simd<T>::type;
  constexpr int L = V::L;
  Scratch<T, L> sc;
  carve(s, true, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W;
  const int64_t nblk = L > 1 ? W / L : 0;
  T* gf = p.grad_features ? sc.gfrow : nullptr;
  T* accd = p.grad_disparity ? sc.accd : nullptr;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    plan_row(s, p.disparity + item * W, sc.plan, static_cast<T*>(nullptr));
    if constexpr (L > 1) plan_blocks<L>(sc.plan, W, sc.blocks, nblk, gf != nullptr);
    if (accd) std::memset(accd, 0, W * sizeof(T));
    // Channels in order: the disparity gradient sums over c = 0, 1, ... in a fixed order.
    for (int64_t c = 0; c < C; ++c) {
      const int64_t off = ((b * C + c) * H + y) * W;
      const T* F = accd ? p.features + off : nullptr;
      const T* g = p.grad_out + off;
      if (gf) std::memset(gf, 0, (W + 2 * L) * sizeof(T));
      if constexpr (L > 1) {
        for (int64_t k = 0; k < nblk; ++k) {
          const Block<L>& blk = sc.blocks[k];
          const int64_t x = k * L;
          if (!blk.fits) {
            if (gf) scatter_range(sc.plan, g, gf, x, x + L);
            if (accd) slope_range(sc.plan, F, g, accd, x, x + L);
            continue;
          }
          const typename V::V gv = V::load(g + x);
          if (accd) {
            typename V::V lo, hi;
            load_window<V>(F, blk, lo, hi);
            const typename V::V fa = V::perm2(lo, V::idx(blk.rel0), hi);
            const typename V::V fb = V::perm2(lo, V::idx(blk.rel1), hi);
            const typename V::V slope = V::fmadd(V::load(sc.plan.ga + x), fa,
                                                 V::mul(V::load(sc.plan.gb + x), fb));
            V::store(accd + x, V::fmadd(gv, slope, V::load(accd + x)));
          }
          if (gf) {
            if (blk.rounds < 0) {
              scatter_range(sc.plan, g, gf, x, x + L);
            } else if (blk.rounds > 0) {
              const typename V::V ca = V::mul(V::load(sc.plan.wa + x), gv);
              const typename V::V cb = V::mul(V::load(sc.plan.wb + x), gv);
              typename V::V acc_lo = V::zero(), acc_hi = V::zero();
              for (int r = 0; r < blk.rounds; ++r) {
                acc_lo = V::add(acc_lo, V::perm2z(blk.mask[r][0], ca, V::idx(blk.idx[r][0]), cb));
                acc_hi = V::add(acc_hi, V::perm2z(blk.mask[r][1], ca, V::idx(blk.idx[r][1]), cb));
              }
              T* win = gf + blk.base;
              V::store(win, V::add(V::load(win), acc_lo));
              V::store(win + L, V::add(V::load(win + L), acc_hi));
            }
          }
        }
      }
      if (gf) scatter_range(sc.plan, g, gf, nblk * L, W);
      if (accd) slope_range(sc.plan, F, g, accd, nblk * L, W);
      if (gf) std::memcpy(p.grad_features + off, gf, W * sizeof(T));
    }
    if (accd) std::memcpy(p.grad_disparity + item * W, accd, W * sizeof(T));
  }
}

}  // namespace

extern const Kernels kernels = {
    scratch_bytes, forward<float>, forward<double>, backward<float>, backward<double>,
};

}  // namespace ES_ISA_NS
}  // namespace disparity_warp
}  // namespace edgestereo
