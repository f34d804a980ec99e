// The disparity-warp algorithm on the SIMD layer (csrc/simd/simd.h), compiled once
// per path by csrc/simd/kernels_<isa>.cpp inside that path's namespace (ES_ISA_NS).
//
// Per row (b, y) the sampling plan (two tap indices and four coefficients per x) is
// computed once from the disparity and reused for every channel. Every pass is then a
// gather, so each output element is written once, by one work item, in a fixed order:
// - forward and disparity gradient: output x reads F[i0[x]] and F[i1[x]];
// - feature gradient, a scatter along the row, becomes a gather per target t through
//   a per-row CSR list of the (x, weight) pairs whose taps land on t (x ascending).
// The block paths (Tuning::blocks) cut a row into blocks of L = N outputs. Where all
// sources of a block lie in a window of 2L elements (true wherever the disparity is
// smooth) the block costs two window loads and a few two-source permutes; other blocks
// and the row tail run scalar code that sums the same terms in the same order.
// Where the tuning says so (Tuning::channel_vectors, per row), groups of L channels
// instead go through channel-vector rows: transposed so that a tap is one vector load
// for L channels whatever the disparity, and the feature gradient scattered per tap
// into transposed accumulator rows (no gather lists); the same sums again.
//
// Storage S (float, double, bf16, fp16) is what the tensors hold; T = compute_t<S> is
// what the plan and every sum are in (float for the 16-bit types): features and
// disparities are converted exactly on load (sv::Io<S>), each output element is
// rounded once on store, and the disparity gradient, summed over channel groups, is
// kept in a T row of the scratch until its last group. So a 16-bit result is the
// float32 kernel's result on the converted inputs, rounded once.
//
// Instructions each path relies on (issue 12 item 5; cheap on Intel and AMD Zen):
// - avx2 (csrc/simd/avx2.h): the lane-parallel plan (Tune::vector_plan) uses vroundps
//   (floor), vcmpps/vblendvps/vandps masks, vcvttps2dq + vpmovsxdq for the int64
//   indices, vperm2f128/vshufps reductions for the window bounds; the window blocks
//   are unaligned vmovups loads, two vpermps + one vblendvps per two-source permute
//   and vfmadd231ps; the partial windows at a row end load with vmaskmovps' load form
//   (one uop on both vendors); every store is a plain vmovups (no vmaskmovps store,
//   microcoded on Zen 2/3; no vmovntps: see tuning.h), the 16-bit types convert with
//   vpmovzxwd + vpslld (bf16 in), integer rounding + vpackusdw (bf16 out), F16C
//   vcvtph2ps / vcvtps2ph (fp16). No gathers. The runs of blocks whose taps do not
//   fit (rough disparities) are scalar loads and stores (one-lane F16C for fp16).
//   The channel-vector rows: 8 x 8 transposes of vunpcklps/vunpckhps, vshufps and
//   vperm2f128, aligned vmovaps loads and stores of the transposed rows at the tap
//   indices, vbroadcastss coefficients, vfmadd231ps; the row tails use vmaskmovps'
//   load form and plain stores through the stack.
//   prefetcht0 for the channel rows (the hardware prefetcher does not follow C
//   interleaved streams).
// - avx512 (UNVERIFIED here: compiled, never run on this project's AMD machine): the
//   same on 16 lanes, vpermt2ps for the two-source permute, vmovntps from 16 MB.
// - neon: the generic tuning, window blocks with the two-source permute as one
//   two-register tbl lookup; portable: the scalar rows only (no variable permute).
#ifndef ES_ISA_NS
#error "include through csrc/simd/ops.h"
#endif

#include "disparity_warp/kernel.h"
#ifdef ES_WARP_CV_KNOB
// bench/kernel_timing.cpp's A/B build only (never in the extension): 0 turns the
// channel-vector rows off, 2 takes them for every row, 1 is the tuning's choice; so
// that one binary times the designs in turns.
extern "C" int es_warp_cv_policy;
#endif

namespace edgestereo {
namespace disparity_warp {
namespace ES_ISA_NS {
namespace {

namespace sv = ::edgestereo::simd::ES_ISA_NS;
#include "disparity_warp/tuning.h"
using Tune = Tuning<sv::kIsa>;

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

template <class T, class S>
void plan_row(const Shape& s, const S* disp, const Plan<T>& p, S* mask, int64_t xb = 0) {
  const int64_t W = s.W;
  const T last = T(W - 1);
  for (int64_t x = xb; x < W; ++x) {
    T xs = T(x) - sv::to_compute(disp[x]);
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
    if (mask) mask[x] = sv::from_compute<S>((valid && xs >= T(0) && xs <= last) ? T(1) : T(0));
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
  int64_t* cur;  // [W], fill cursors (of the first taps, on a monotone row)
  int64_t* nb;   // [W + 1], second-tap counts, then their fill cursors
  int64_t* src;  // [2W]
  T* wt;         // [2W]
};

// Two counters per target, one per tap kind: with a constant or smooth disparity x's
// second tap and x + 1's first land on the same target, and one shared counter made
// each increment wait for the previous one's store (store-to-load forwarding: plan_csr
// was ~35 cycles per x on Zen 3, a sixth of the backward, perf). Where the rows'
// first taps do not decrease along x (wherever the disparity's slope is below 1), a
// target's second-tap entries all come before its first-tap ones, so each kind fills
// with its own cursors, again without a chain; other rows fill with one cursor per
// target. Both orders are the same entries in increasing x: the same lists.
template <class T>
void plan_csr(const Plan<T>& p, int64_t W, const Csr<T>& q) {
  int64_t* na = q.off;  // first-tap counts at t + 1, turned into offsets in place
  for (int64_t t = 0; t <= W; ++t) na[t] = q.nb[t] = 0;
  bool mono = true;
  int64_t last = -1;
  for (int64_t x = 0; x < W; ++x) {
    const bool a = p.wa[x] != T(0), b = p.wb[x] != T(0);
    na[p.i0[x] + 1] += a;
    q.nb[p.i1[x] + 1] += b;
    // The entry's "first-tap target" (i1 = i0 + 1 wherever both taps count).
    const int64_t key = a ? p.i0[x] : p.i1[x] - 1;
    mono &= !(a || b) || key >= last;
    last = (a || b) ? key : last;
  }
  int64_t sum = 0;
  for (int64_t t = 0; t < W; ++t) {
    const int64_t ca = na[t + 1], cb = q.nb[t + 1];
    q.cur[t] = mono ? sum + cb : sum;
    q.nb[t] = sum;
    sum += ca + cb;
    q.off[t + 1] = sum;
  }
  q.off[0] = 0;
  int64_t* curb = mono ? q.nb : q.cur;
  for (int64_t x = 0; x < W; ++x) {
    if (p.wa[x] != T(0)) {
      const int64_t e = q.cur[p.i0[x]]++;
      q.src[e] = x;
      q.wt[e] = p.wa[x];
    }
    if (p.wb[x] != T(0)) {
      const int64_t e = curb[p.i1[x]]++;
      q.src[e] = x;
      q.wt[e] = p.wb[x];
    }
  }
}

template <class T, class S>
inline void forward_range(const Plan<T>& p, const S* F, S* out, int64_t xb, int64_t xe) {
  for (int64_t x = xb; x < xe; ++x)
    out[x] = sv::from_compute<S>(p.wa[x] * sv::to_compute(F[p.i0[x]]) + p.wb[x] * sv::to_compute(F[p.i1[x]]));
}

template <class T, class S>
inline void scatter_range(const Csr<T>& q, const S* g, S* gf, int64_t tb, int64_t te) {
  for (int64_t t = tb; t < te; ++t) {
    T acc = T(0);
    for (int64_t e = q.off[t]; e < q.off[t + 1]; ++e) acc += q.wt[e] * sv::to_compute(g[q.src[e]]);
    gf[t] = sv::from_compute<S>(acc);
  }
}

// The same ranges for C channel rows HW elements apart, channel-inner: a lane's plan
// (two indices, two weights) or a target's CSR entries are loaded once for four
// channels instead of once per channel (3 loads per output instead of 6 in the
// forward). For the block paths' runs of blocks whose taps do not fit a window
// (rough disparities). Each output sums the same terms in the same order as above.
template <class T, class S>
inline void forward_range_rows(const Plan<T>& p, const S* F, S* out, int64_t HW, int64_t C,
                               int64_t xb, int64_t xe) {
  using sv::from_compute;
  int64_t c = 0;
  for (; c + 4 <= C; c += 4) {
    const S *F0 = F + c * HW, *F1 = F0 + HW, *F2 = F1 + HW, *F3 = F2 + HW;
    S *o0 = out + c * HW, *o1 = o0 + HW, *o2 = o1 + HW, *o3 = o2 + HW;
    for (int64_t x = xb; x < xe; ++x) {
      const int64_t a = p.i0[x], b = p.i1[x];
      const T wa = p.wa[x], wb = p.wb[x];
      const T v0 = wa * sv::to_compute(F0[a]) + wb * sv::to_compute(F0[b]);
      const T v1 = wa * sv::to_compute(F1[a]) + wb * sv::to_compute(F1[b]);
      const T v2 = wa * sv::to_compute(F2[a]) + wb * sv::to_compute(F2[b]);
      const T v3 = wa * sv::to_compute(F3[a]) + wb * sv::to_compute(F3[b]);
      o0[x] = from_compute<S>(v0);
      o1[x] = from_compute<S>(v1);
      o2[x] = from_compute<S>(v2);
      o3[x] = from_compute<S>(v3);
    }
  }
  for (; c < C; ++c) forward_range(p, F + c * HW, out + c * HW, xb, xe);
}

template <class T, class S>
inline void scatter_range_rows(const Csr<T>& q, const S* g, S* gf, int64_t HW, int64_t C,
                               int64_t tb, int64_t te) {
  using sv::from_compute;
  int64_t c = 0;
  for (; c + 4 <= C; c += 4) {
    const S *g0 = g + c * HW, *g1 = g0 + HW, *g2 = g1 + HW, *g3 = g2 + HW;
    S *f0 = gf + c * HW, *f1 = f0 + HW, *f2 = f1 + HW, *f3 = f2 + HW;
    for (int64_t t = tb; t < te; ++t) {
      T a0 = T(0), a1 = T(0), a2 = T(0), a3 = T(0);
      for (int64_t e = q.off[t], e1 = q.off[t + 1]; e < e1; ++e) {
        const int64_t x = q.src[e];
        const T w = q.wt[e];
        a0 += w * sv::to_compute(g0[x]);
        a1 += w * sv::to_compute(g1[x]);
        a2 += w * sv::to_compute(g2[x]);
        a3 += w * sv::to_compute(g3[x]);
      }
      f0[t] = from_compute<S>(a0);
      f1[t] = from_compute<S>(a1);
      f2[t] = from_compute<S>(a2);
      f3[t] = from_compute<S>(a3);
    }
  }
  for (; c < C; ++c) scatter_range(q, g + c * HW, gf + c * HW, tb, te);
}

// forward_range_rows for a 16-bit storage type through float rows: the C <= kGroup
// channels' taps [lo, hi] of the range are widened into `buf` (rows W apart, vector
// conversions), the float32 instantiation computes the outputs into the second half
// of `buf`, and they are rounded back with vector conversions. The scalar loop with
// per-tap shifts and per-output rounding ran the rough bf16 forward at 1.6-2.8x its
// float32 time (kernel_timing, C32 544x960); this is the float32 loop plus two
// conversion passes, and the same arithmetic bit for bit (the float32 kernel runs
// that very loop).
template <class T, class S>
inline void forward_run(const Plan<T>& p, const S* F, S* out, int64_t HW, int64_t C, int64_t W,
                        int64_t xb, int64_t xe, T* buf) {
  if constexpr (sv::Io<S>::kNative) {
    forward_range_rows(p, F, out, HW, C, xb, xe);
  } else {
    if (xe <= xb) return;
    int64_t lo = W, hi = -1;
    for (int64_t x = xb; x < xe; ++x) {
      lo = p.i0[x] < lo ? p.i0[x] : lo;
      hi = p.i1[x] > hi ? p.i1[x] : hi;
    }
    T* fb = buf;
    T* ob = buf + C * W;
    for (int64_t c = 0; c < C; ++c) sv::convert_n(F + c * HW + lo, fb + c * W + lo, hi - lo + 1);
    forward_range_rows(p, static_cast<const T*>(fb), ob, W, C, xb, xe);
    for (int64_t c = 0; c < C; ++c) sv::convert_n(ob + c * W + xb, out + c * HW + xb, xe - xb);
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

// Forward / disparity-gradient block: lane l reads window positions rel0[l], rel1[l]
// (kept as the permute's index registers) with weights wa[l], wb[l].
template <class V>
struct TapBlock {
  typename V::PI rel0, rel1;
  typename V::T wa[V::N], wb[V::N];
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
  constexpr int L = V::N;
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
    b.rel0 = V::perm_index(rel0);
    b.rel1 = V::perm_index(rel1);
  }
}

// The plan of lanes x .. x + N - 1 and their tap block in one pass: plan_row's and
// plan_tap_blocks' arithmetic, lane-parallel. Positions and indices are computed as
// floating-point integers, exact since W < 2^24; nothing non-finite reaches an
// integer conversion (invalid lanes are zeroed first).
template <class V, class S>
void plan_block(const Shape& s, const S* disp, int64_t x, const Plan<typename V::T>& p, S* mask,
                TapBlock<V>& b) {
  using T = typename V::T;
  using Io = sv::Io<S>;
  using R = typename V::R;
  using M = typename V::M;
  const R zero = V::zero(), one = V::set1(T(1));
  const R last = V::set1(T(s.W - 1)), width = V::set1(T(s.W));
  R xs = V::sub(V::add(V::set1(T(x)), V::iota()), Io::loadu(disp + x));
  M valid, slope;
  if (s.border) {
    valid = V::eq(V::sub(xs, xs), zero);  // finite
    slope = V::both(valid, V::both(V::gt(xs, zero), V::lt(xs, last)));
    xs = V::min(V::max(xs, zero), last);  // (NaN -> 0: max returns its second operand)
  } else {
    valid = V::both(V::ge(xs, V::set1(T(-1))), V::lt(xs, width));
    slope = valid;
  }
  xs = V::select(valid, xs);
  if (mask) Io::storeu(mask + x, V::select(V::both(valid, V::both(V::ge(xs, zero), V::le(xs, last))), one));
  const R fl = V::floor(xs), w = V::sub(xs, fl), fl1 = V::add(fl, one);  // fl in [-1, W - 1]
  const M v0 = V::both(valid, V::ge(fl, zero)), v1 = V::both(valid, V::lt(fl1, width));
  const R i0 = V::select(v0, fl), i1 = V::select(v1, fl1, V::select(valid, last));
  const R wa = V::select(v0, V::sub(one, w)), wb = V::select(v1, w);
  V::storeu(p.wa + x, wa);
  V::storeu(p.wb + x, wb);
  V::storeu(p.ga + x, V::select(V::both(slope, v0), one));
  V::storeu(p.gb + x, V::select(V::both(slope, v1), V::set1(T(-1))));
  V::store_index(p.i0 + x, i0);
  V::store_index(p.i1 + x, i1);
  // Lanes reading a tap for the output or a gradient (reads_taps).
  const M reads = V::either(V::either(V::ne(wa, zero), V::ne(wb, zero)), V::both(slope, V::either(v0, v1)));
  T lo = T(0), hi = T(0);
  if (V::any(reads)) {
    lo = V::reduce_min(reads, i0);
    hi = V::reduce_max(reads, i1);
  }
  b.win = make_window(int64_t(lo), int64_t(hi), s.W, V::N);
  const R base = V::set1(lo);
  b.rel0 = V::perm_index(V::select(reads, V::sub(i0, base)));
  b.rel1 = V::perm_index(V::select(reads, V::sub(i1, base)));
  V::storeu(b.wa, wa);
  V::storeu(b.wb, wb);
}

// The row's plan and its tap blocks: lane-parallel where the path's tuning says so.
template <class V, class T, class S>
void plan_row_blocks(const Shape& s, const S* disp, const Plan<T>& p, S* mask,
                     TapBlock<V>* taps) {
  if constexpr (Tune::vector_plan) {
    if (s.W < (int64_t(1) << 24)) {
      const int64_t nblk = s.W / V::N;
      for (int64_t k = 0; k < nblk; ++k) plan_block<V>(s, disp, k * V::N, p, mask, taps[k]);
      plan_row(s, disp, p, mask, nblk * V::N);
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

template <class S>
inline void load_window(const S* row, const Window& win, typename sv::Io<S>::R& lo,
                        typename sv::Io<S>::R& hi) {
  using Io = sv::Io<S>;
  constexpr int L = Io::N;
  const S* w = row + win.base;
  if (win.avail == 2 * L) {
    lo = Io::loadu(w);
    hi = Io::loadu(w + L);
  } else if (win.avail > L) {
    lo = Io::loadu(w);
    hi = Io::load_n(w + L, win.avail - L);
  } else {
    lo = Io::load_n(w, win.avail);
    hi = Io::V::zero();
  }
}

template <class T>
constexpr int64_t tap_block_bytes() {
  if constexpr (Tune::blocks) return sizeof(TapBlock<sv::Vec<T>>);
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
  T* gd;  // backward: the disparity-gradient row's sums (16-bit storage only)
  T* rows;  // forward, 16-bit storage: 2 kGroup rows of W for forward_run
  T* ft;    // channel-vector rows: features as [W][L] (Tune::channel_vectors)
  T* gt;    // backward: grad_out as [W][L]
};

inline int64_t align64(int64_t n) { return (n + 63) & ~int64_t(63); }

// Lays the scratch out at `base` (or only sizes it, base == nullptr); returns bytes.
template <class T, int L>
int64_t carve(const Shape& s, bool backward, bool half, char* base, Scratch<T, L>* sc) {
  const int64_t W = s.W, nblk = Tune::blocks ? W / L : 0;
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
  sc->gd = nullptr;
  sc->rows = nullptr;
  sc->ft = sc->gt = nullptr;
  if (Tune::channel_vectors) {
    sc->ft = reinterpret_cast<T*>(take(W * L * sizeof(T)));
    if (backward) sc->gt = reinterpret_cast<T*>(take(W * L * sizeof(T)));
  }
  if (!backward && half && Tune::blocks) sc->rows = reinterpret_cast<T*>(take(2 * Tune::group * W * sizeof(T)));
  if (backward) {
    sc->csr.off = reinterpret_cast<int64_t*>(take((W + 1) * 8));
    sc->csr.cur = reinterpret_cast<int64_t*>(take(W * 8));
    sc->csr.nb = reinterpret_cast<int64_t*>(take((W + 1) * 8));
    sc->csr.src = reinterpret_cast<int64_t*>(take(2 * W * 8));
    sc->csr.wt = reinterpret_cast<T*>(take(2 * W * sizeof(T)));
    sc->wins = reinterpret_cast<Window*>(take(nblk * sizeof(Window)));
    sc->slots = reinterpret_cast<Slot<L, T>*>(take(nblk * kMaxSlots * sizeof(Slot<L, T>)));
    if (half) sc->gd = reinterpret_cast<T*>(take(W * sizeof(T)));
  }
  return off;
}

// elem_size: of the storage type (2: bf16 / fp16, computed in float).
int64_t scratch_bytes(const Shape& s, int64_t elem_size, bool backward) {
  if (elem_size <= 4) {
    Scratch<float, sv::Vec<float>::N> sc;
    return carve(s, backward, elem_size == 2, nullptr, &sc);
  }
  Scratch<double, sv::Vec<double>::N> sc;
  return carve(s, backward, false, nullptr, &sc);
}

// Outputs far larger than the caches are written with streaming stores where the
// path's tuning says so (Tune::stream_bytes): no read for ownership of lines that are
// about to be overwritten whole (a third of the forward's memory traffic). Smaller
// ones stay in cache for whatever reads them next.
template <class S, int L>
inline bool streams(const Shape& s, const S* base) {
  return s.B * s.C * s.H * s.W * int64_t(sizeof(S)) >= Tune::stream_bytes && s.W % L == 0 &&
         reinterpret_cast<uintptr_t>(base) % (L * sizeof(S)) == 0;
}

// Streaming stores are weakly ordered: publish them before returning.
inline void fence_streams() { sv::stream_fence(); }

// The SIMD rows run block-outer, channel-inner: a block's indices and weights stay in
// registers for all C channels, whose rows are H * W elements apart. The hardware
// prefetcher cannot follow C interleaved streams, so each channel fetches its line
// kAhead blocks ahead (into the next row, which follows in memory, near the row end).
constexpr int64_t kAhead = Tune::ahead;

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

// Channels are walked in groups of kGroup per block (Tune::group).
constexpr int64_t kGroup = Tune::group;

// ---------------------------------------------------------------------------
// Channel-vector rows (Tune::channel_vectors): a group of L = N channels' rows is
// transposed into a [W][L] buffer (L1/L2-resident), so that the L channels at one
// position are one vector: every tap is one aligned vector load at its index and
// every plan coefficient one broadcast, whatever the disparity, and the outputs are
// transposed back into the channel rows L positions at a time (full-vector stores).
// The same terms in the same order as the window blocks and the scalar rows.
// The row passes prefetch the rows of the pass after them (Ahead) rather than their
// own rows a fixed distance ahead: in two runs of the backward on C32 544x960
// (bench/kernel_timing.cpp, 2 threads, Zen 3, against the window blocks in turns) the
// rough rows went from 15.9 / 17.3 ms (0.58 / 0.61x) to 15.8 / 15.4 ms (0.58 / 0.57x),
// the smooth ones 0.86 / 0.89x -> 0.84 / 0.83x; own-row distances of 64 to 1024
// elements measured no better than 64.
constexpr int64_t kCvAhead = 64;  // elements; only where no earlier pass prefetched

// Rows a later pass will touch: a pass prefetches their tile x beside its own, so
// that the later pass finds them in cache.
template <class S>
struct Ahead {
  const S* base;  // null: nothing
  int64_t start;
  bool write;
};
template <class S>
inline Ahead<S> ahead(const S* base, int64_t start, bool write) {
  return Ahead<S>{start >= 0 ? base : nullptr, start, write};
}
template <int L, class S>
inline void prefetch_tile(const Ahead<S>& a, int64_t HW, int64_t size, int64_t x) {
  constexpr int64_t e = sizeof(S);
  if (!a.base || (x * e) % 64 >= L * e) return;  // once per line
  for (int c = 0; c < L; ++c) {
    const int64_t at = a.start + c * HW + x;
    if (at >= size) break;
    if (a.write) {
      __builtin_prefetch(a.base + at, 1, 3);
    } else {
      __builtin_prefetch(a.base + at, 0, 3);
    }
  }
}

// dst[x * L + c] = src row c at x, for the L rows at r.start + c * r.HW.
template <class V, class S, class A>
void to_channel_vectors(const Rows<typename V::T>& r, const S* src, typename V::T* dst,
                        const Ahead<A>& next) {
  using Io = sv::Io<S>;
  constexpr int L = V::N;
  const int64_t W = r.W, full = W / L * L;
  typename V::R v[L];
  for (int64_t x = 0; x < full; x += L) {
    prefetch_tile<L>(next, r.HW, r.size, x);
    for (int c = 0; c < L; ++c) {
      const int64_t row = r.start + c * r.HW;
      v[c] = Io::loadu(src + row + x);
    }
    V::transpose(v);
    for (int j = 0; j < L; ++j) V::store(dst + (x + j) * L, v[j]);
  }
  if (full < W) {
    for (int c = 0; c < L; ++c) v[c] = Io::load_n(src + r.start + c * r.HW + full, W - full);
    V::transpose(v);
    for (int64_t j = 0; j < W - full; ++j) V::store(dst + (full + j) * L, v[j]);
  }
}

// Stores the transposed tile v (v[c]: channel c at x .. x + n - 1) into the L rows.
template <class V, class S>
inline void from_channel_vectors(const Rows<typename V::T>& r, typename V::R* v, S* out, int64_t x,
                                 int64_t n) {
  using Io = sv::Io<S>;
  constexpr int L = V::N;
  V::transpose(v);
  for (int c = 0; c < L; ++c) {
    const int64_t row = r.start + c * r.HW;
    if (n == L) {
      Io::storeu(out + row + x, v[c]);
    } else {
      Io::store_n(out + row + x, v[c], n);
    }
  }
}

// out[x] = wa[x] * F[i0[x]] + wb[x] * F[i1[x]] for the group's L channels at once.
// next: the first row of the next group (-1: none), prefetched by the second pass.
template <class V, class S>
void forward_cv(const Rows<typename V::T>& r, const Plan<typename V::T>& p, const S* F, S* out,
                typename V::T* ft, int64_t next) {
  constexpr int L = V::N;
  to_channel_vectors<V>(r, F, ft, ahead(static_cast<const S*>(out), r.start, true));
  const Ahead<S> nf = ahead(F, next, false);
  typename V::R o[L];
  for (int64_t x = 0; x < r.W; x += L) {
    const int64_t n = r.W - x < L ? r.W - x : L;
    prefetch_tile<L>(nf, r.HW, r.size, x);
    for (int64_t j = 0; j < n; ++j) {
      const int64_t xi = x + j;
      o[j] = V::fmadd(V::bcast(p.wa + xi), V::load(ft + p.i0[xi] * L),
                      V::mul(V::bcast(p.wb + xi), V::load(ft + p.i1[xi] * L)));
    }
    for (int64_t j = n; j < L; ++j) o[j] = V::zero();
    from_channel_vectors<V>(r, o, out, x, n);
  }
}

// Both gradients for the group's L channels: the features transposed (for the
// disparity gradient), then one pass over grad_out's tiles that sums the disparity
// gradient (channel c = 0, 1, ... in turn per lane, continuing gd) and scatters each
// position's transposed grad_out vector into the feature gradient's [W][L]
// accumulator rows at its two taps (x ascending, taps of weight 0 left out: the
// per-target sums of the CSR lists, term for term and in their order, without
// building them), then the accumulator transposed into the channel rows.
template <class V, class S>
void backward_cv(const Rows<typename V::T>& r, const Scratch<typename V::T, V::N>& sc,
                 const Pointers<S>& p, typename V::T* gd, int64_t next) {
  using T = typename V::T;
  using Io = sv::Io<S>;
  using VIo = sv::Io<T>;
  using R = typename V::R;
  constexpr int L = V::N;
  const int64_t W = r.W;
  const Plan<T>& pl = sc.plan;
  T *ft = sc.ft, *acc_rows = sc.gt;
  // Each pass prefetches what the next one reads or writes: grad_out, then the
  // feature gradient's rows, then the next group's first rows.
  if (gd) to_channel_vectors<V>(r, p.features, ft, ahead(p.grad_out, r.start, false));
  if (p.grad_features) std::memset(acc_rows, 0, size_t(W) * L * sizeof(T));
  const Ahead<S> ngf = ahead(static_cast<const S*>(p.grad_features), p.grad_features ? r.start : -1, true);
  for (int64_t x = 0; x < W; x += L) {
    const int64_t n = W - x < L ? W - x : L;
    prefetch_tile<L>(ngf, r.HW, r.size, x);
    R gv[L];
    for (int c = 0; c < L; ++c) {
      const int64_t row = r.start + c * r.HW;
      if (!gd) prefetch_read(p.grad_out, row + x + kCvAhead, r.size);
      gv[c] = n == L ? Io::loadu(p.grad_out + row + x) : Io::load_n(p.grad_out + row + x, n);
    }
    if (gd) {
      R sl[L];
      for (int64_t j = 0; j < n; ++j) {
        const int64_t xi = x + j;
        sl[j] = V::fmadd(V::bcast(pl.ga + xi), V::load(ft + pl.i0[xi] * L),
                         V::mul(V::bcast(pl.gb + xi), V::load(ft + pl.i1[xi] * L)));
      }
      for (int64_t j = n; j < L; ++j) sl[j] = V::zero();
      V::transpose(sl);
      R acc = r.first ? V::zero() : (n == L ? V::loadu(gd + x) : VIo::load_n(gd + x, n));
      for (int c = 0; c < L; ++c) acc = V::fmadd(gv[c], sl[c], acc);
      if (n == L) {
        V::storeu(gd + x, acc);
      } else {
        VIo::store_n(gd + x, acc, n);
      }
    }
    if (p.grad_features) {
      V::transpose(gv);
      for (int64_t j = 0; j < n; ++j) {
        const int64_t xi = x + j;
        if (pl.wa[xi] != T(0)) {
          T* a = acc_rows + pl.i0[xi] * L;
          V::store(a, V::fmadd(V::bcast(pl.wa + xi), gv[j], V::load(a)));
        }
        if (pl.wb[xi] != T(0)) {
          T* b = acc_rows + pl.i1[xi] * L;
          V::store(b, V::fmadd(V::bcast(pl.wb + xi), gv[j], V::load(b)));
        }
      }
    }
  }
  if (!p.grad_features) return;
  const Ahead<S> nx = ahead(gd ? p.features : p.grad_out, next, false);
  R a[L];
  for (int64_t t = 0; t < W; t += L) {
    const int64_t n = W - t < L ? W - t : L;
    prefetch_tile<L>(nx, r.HW, r.size, t);
    for (int64_t j = 0; j < n; ++j) a[j] = V::load(acc_rows + (t + j) * L);
    for (int64_t j = n; j < L; ++j) a[j] = V::zero();
    from_channel_vectors<V>(r, a, p.grad_features, t, n);
  }
}

template <class V, bool kFull, bool kStream, class S>
void forward_block(const Rows<typename V::T>& r, const TapBlock<V>& blk, const S* F, S* out,
                   int64_t x) {
  using Io = sv::Io<S>;
  constexpr int L = V::N;
  const typename V::PI r0 = blk.rel0, r1 = blk.rel1;
  const typename V::R wa = V::loadu(blk.wa), wb = V::loadu(blk.wb);
  const int64_t base = blk.win.base;
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(F, row + base + kAhead * L, r.size);
    if (!kStream) prefetch_write(out, row + x + kAhead * L, r.size);
    typename V::R lo, hi;
    if (kFull) {
      lo = Io::loadu(F + row + base);
      hi = Io::loadu(F + row + base + L);
    } else {
      load_window(F + row, blk.win, lo, hi);
    }
    const typename V::R o = V::fmadd(wa, V::perm2(lo, r0, hi), V::mul(wb, V::perm2(lo, r1, hi)));
    S* dst = out + row + x;
    if (kStream) {
      Io::stream(dst, o);
    } else {
      Io::storeu(dst, o);
    }
  }
}

template <class V, bool kStream, class S>
void forward_row_simd(const Rows<typename V::T>& r, const Plan<typename V::T>& plan,
                      const TapBlock<V>* blocks, const S* F, S* out, typename V::T* rows) {
  constexpr int L = V::N;
  const int64_t nblk = r.W / L;
  for (int64_t k = 0; k < nblk; ++k) {
    const TapBlock<V>& blk = blocks[k];
    const int64_t x = k * L;
    if (blk.win.n < 0) {
      // A run of blocks whose taps do not fit (rough disparities) in one scalar range
      // per channel, as the portable path does: per-block calls cost more than the
      // range's own work there.
      int64_t ke = k + 1;
      while (ke < nblk && blocks[ke].win.n < 0) ++ke;
      forward_run(plan, F + r.start, out + r.start, r.HW, r.C, r.W, x, ke * L, rows);
      k = ke - 1;
    } else if (blk.win.avail == 2 * L) {
      forward_block<V, true, kStream>(r, blk, F, out, x);
    } else {
      forward_block<V, false, kStream>(r, blk, F, out, x);
    }
  }
  forward_run(plan, F + r.start, out + r.start, r.HW, r.C, r.W, nblk * L, r.W, rows);
}

// The first row of the channel group at c of this work item, or of the next item's
// first group when c is past the channels (-1 past the chunk's last item).
inline int64_t next_group(const Shape& s, int64_t item, int64_t end, int64_t c) {
  if (c >= s.C) {
    c = 0;
    if (++item >= end) return -1;
  }
  const int64_t y = item % s.H, b = item / s.H;
  return ((b * s.C + c) * s.H + y) * s.W;
}

// Whether a row's groups of L channels take the channel-vector rows: where the
// path's tuning says so, for rows with at least 1 / share of their blocks not fitting
// a window (share 0: every row).
template <class V>
bool channel_vector_row(const TapBlock<V>* taps, int64_t nblk, int64_t share) {
  if constexpr (!Tune::channel_vectors) {
    return false;
  } else {
#ifdef ES_WARP_CV_KNOB
    if (es_warp_cv_policy != 1) return es_warp_cv_policy == 2;
#endif
    if (share == 0) return true;
    int64_t rough = 0;
    for (int64_t k = 0; k < nblk; ++k) rough += taps[k].win.n < 0;
    return rough * share >= nblk;
  }
}

template <class S>
void forward(const Shape& s, const Pointers<S>& p, void* scratch, int64_t begin, int64_t end) {
  using T = sv::compute_t<S>;
  using V = sv::Vec<T>;
  constexpr int L = V::N;
  Scratch<T, L> sc;
  carve(s, false, !sv::Io<S>::kNative, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W, HW = H * W;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    S* mask = p.mask ? p.mask + item * W : nullptr;
    const Rows<T> r{C, W, HW, (b * C * H + y) * W, s.B * C * HW, true};
    if constexpr (Tune::blocks) {
      TapBlock<V>* blocks = static_cast<TapBlock<V>*>(sc.taps);
      plan_row_blocks<V>(s, p.disparity + item * W, sc.plan, mask, blocks);
      const bool nt = streams<S, L>(s, p.out);
      int64_t c0 = 0;
      if (channel_vector_row<V>(blocks, W / L, sv::Io<S>::kNative ? Tune::cv_share_forward : Tune::cv_share_forward_half)) {
        for (; c0 + L <= C; c0 += L) {
          const Rows<T> rg{L, W, HW, r.start + c0 * HW, r.size, c0 == 0};
          forward_cv<V>(rg, sc.plan, p.features, p.out, sc.ft, next_group(s, item, end, c0 + L));
        }
      }
      for (; c0 < C; c0 += kGroup) {
        const Rows<T> rg{C - c0 < kGroup ? C - c0 : kGroup, W, HW, r.start + c0 * HW, r.size,
                         c0 == 0};
        if (nt) {
          forward_row_simd<V, true>(rg, sc.plan, blocks, p.features, p.out, sc.rows);
        } else {
          forward_row_simd<V, false>(rg, sc.plan, blocks, p.features, p.out, sc.rows);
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
template <class V, class S>
void slope_block(const Rows<typename V::T>& r, const Plan<typename V::T>& plan,
                 const TapBlock<V>& blk, const S* F, const S* g, typename V::T* gd, int64_t x) {
  constexpr int L = V::N;
  const typename V::PI r0 = blk.rel0, r1 = blk.rel1;
  const typename V::R ga = V::loadu(plan.ga + x), gb = V::loadu(plan.gb + x);
  const int64_t base = blk.win.base;
  typename V::R acc = r.first ? V::zero() : V::loadu(gd + x);
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(F, row + base + kAhead * L, r.size);
    typename V::R lo, hi;
    load_window(F + row, blk.win, lo, hi);
    const typename V::R slope = V::fmadd(ga, V::perm2(lo, r0, hi), V::mul(gb, V::perm2(lo, r1, hi)));
    acc = V::fmadd(sv::Io<S>::loadu(g + row + x), slope, acc);
  }
  V::storeu(gd + x, acc);
}

// The same sums for lanes [xb, xe) in scalar code (the portable path's rows),
// four lanes at a time: each lane's sum over c = 0, 1, ... is one chain of dependent
// FMAs, so one lane at a time runs at the FMA latency; four chains overlap.
template <class T, class S>
void slope_lanes(const Rows<T>& r, const Plan<T>& plan, const S* F, const S* g, T* gd,
                 int64_t xb, int64_t xe) {
  int64_t x = xb;
  for (; x + 4 <= xe; x += 4) {
    int64_t a[4], b[4];
    T ga[4], gb[4], acc[4];
    for (int j = 0; j < 4; ++j) {
      a[j] = plan.i0[x + j];
      b[j] = plan.i1[x + j];
      ga[j] = plan.ga[x + j];
      gb[j] = plan.gb[x + j];
      acc[j] = r.first ? T(0) : gd[x + j];
    }
    for (int64_t c = 0; c < r.C; ++c) {
      const S* Fr = F + r.start + c * r.HW;
      const S* gr = g + r.start + c * r.HW + x;
      for (int j = 0; j < 4; ++j)
        acc[j] += sv::to_compute(gr[j]) * (ga[j] * sv::to_compute(Fr[a[j]]) + gb[j] * sv::to_compute(Fr[b[j]]));
    }
    for (int j = 0; j < 4; ++j) gd[x + j] = acc[j];
  }
  for (; x < xe; ++x) {
    T acc = r.first ? T(0) : gd[x];
    for (int64_t c = 0; c < r.C; ++c) {
      const int64_t row = r.start + c * r.HW;
      acc += sv::to_compute(g[row + x]) * (plan.ga[x] * sv::to_compute(F[row + plan.i0[x]]) +
                                           plan.gb[x] * sv::to_compute(F[row + plan.i1[x]]));
    }
    gd[x] = acc;
  }
}

// Feature gradient of block k: N slots, each a masked permute of the g window.
template <class V, int N, bool kStream, class S>
void gather_block(const Rows<typename V::T>& r, const Window& win,
                  const Slot<V::N, typename V::T>* sl, const S* g, S* gf, int64_t x) {
  constexpr int L = V::N;
  typename V::R w[N];
  typename V::PI idx[N];
  typename V::M mask[N];
  for (int j = 0; j < N; ++j) {
    w[j] = V::loadu(sl[j].w);
    idx[j] = V::perm_index(sl[j].idx);
    mask[j] = V::bits(sl[j].mask);
  }
  for (int64_t c = 0; c < r.C; ++c) {
    const int64_t row = r.start + c * r.HW;
    prefetch_read(g, row + win.base + kAhead * L, r.size);
    if (!kStream) prefetch_write(gf, row + x + kAhead * L, r.size);
    typename V::R lo, hi;
    load_window(g + row, win, lo, hi);
    typename V::R acc = V::mul(w[0], V::perm2z(mask[0], lo, idx[0], hi));
    for (int j = 1; j < N; ++j) acc = V::fmadd(w[j], V::perm2z(mask[j], lo, idx[j], hi), acc);
    if (kStream) {
      sv::Io<S>::stream(gf + row + x, acc);
    } else {
      sv::Io<S>::storeu(gf + row + x, acc);
    }
  }
}

template <class V, bool kStream, class S>
void gather_block_n(const Rows<typename V::T>& r, const Window& win,
                    const Slot<V::N, typename V::T>* sl, const S* g, S* gf, int64_t x) {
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

// The disparity gradient of lanes [xb, xe) over the group's C channels (rows HW
// apart), channel-inner: a lane's plan is loaded once for the group instead of once per
// channel, and the group's lines of g are the ones its feature gradient reads in the
// same pass. For the blocks whose taps do not fit and the row tail. Each lane sums
// c = 0, 1, ... in turn, continuing the previous groups' sum in gd.
template <class T, class S>
inline void slope_range_rows(const Plan<T>& plan, const S* F, const S* g, T* gd, int64_t HW,
                             int64_t C, bool first, int64_t xb, int64_t xe) {
  if (C == 4) {
    const S *F1 = F + HW, *F2 = F1 + HW, *F3 = F2 + HW;
    const S *g1 = g + HW, *g2 = g1 + HW, *g3 = g2 + HW;
    for (int64_t x = xb; x < xe; ++x) {
      const int64_t a = plan.i0[x], b = plan.i1[x];
      const T ga = plan.ga[x], gb = plan.gb[x];
      T acc = first ? T(0) : gd[x];
      acc += sv::to_compute(g[x]) * (ga * sv::to_compute(F[a]) + gb * sv::to_compute(F[b]));
      acc += sv::to_compute(g1[x]) * (ga * sv::to_compute(F1[a]) + gb * sv::to_compute(F1[b]));
      acc += sv::to_compute(g2[x]) * (ga * sv::to_compute(F2[a]) + gb * sv::to_compute(F2[b]));
      acc += sv::to_compute(g3[x]) * (ga * sv::to_compute(F3[a]) + gb * sv::to_compute(F3[b]));
      gd[x] = acc;
    }
    return;
  }
  for (int64_t x = xb; x < xe; ++x) {
    const int64_t a = plan.i0[x], b = plan.i1[x];
    const T ga = plan.ga[x], gb = plan.gb[x];
    T acc = first ? T(0) : gd[x];
    for (int64_t c = 0; c < C; ++c) {
      const S* Fr = F + c * HW;
      acc += sv::to_compute(g[c * HW + x]) * (ga * sv::to_compute(Fr[a]) + gb * sv::to_compute(Fr[b]));
    }
    gd[x] = acc;
  }
}

template <class V, bool kStream, class S>
void backward_row_simd(const Rows<typename V::T>& r, const Scratch<typename V::T, V::N>& sc,
                       const Pointers<S>& p, typename V::T* gd) {
  constexpr int L = V::N;
  const int64_t nblk = r.W / L;
  const TapBlock<V>* taps = static_cast<const TapBlock<V>*>(sc.taps);
  // Runs of blocks that take the scalar code (rough disparities) go in one range for
  // the group's channels, as in the forward; ks, kf: the blocks done so far by the
  // disparity and the feature gradient.
  int64_t ks = 0, kf = 0;
  for (int64_t k = 0; k < nblk; ++k) {
    const int64_t x = k * L;
    if (gd && k >= ks) {
      if (taps[k].win.n >= 0) {
        slope_block<V>(r, sc.plan, taps[k], p.features, p.grad_out, gd, x);
      } else {
        ks = k + 1;
        while (ks < nblk && taps[ks].win.n < 0) ++ks;
        slope_range_rows(sc.plan, p.features + r.start, p.grad_out + r.start, gd, r.HW, r.C,
                         r.first, x, ks * L);
      }
    }
    if (p.grad_features && k >= kf) {
      const Window& win = sc.wins[k];
      S* gf = p.grad_features;
      if (win.n < 0) {
        kf = k + 1;
        while (kf < nblk && sc.wins[kf].n < 0) ++kf;
        scatter_range_rows(sc.csr, p.grad_out + r.start, gf + r.start, r.HW, r.C, x, kf * L);
      } else if (win.n == 0) {
        for (int64_t c = 0; c < r.C; ++c) sv::Io<S>::storeu(gf + r.start + c * r.HW + x, V::zero());
      } else {
        gather_block_n<V, kStream>(r, win, sc.slots + k * kMaxSlots, p.grad_out, gf, x);
      }
    }
  }
  if (gd) {
    slope_range_rows(sc.plan, p.features + r.start, p.grad_out + r.start, gd, r.HW, r.C, r.first,
                     nblk * L, r.W);
  }
  if (p.grad_features) {
    scatter_range_rows(sc.csr, p.grad_out + r.start, p.grad_features + r.start, r.HW, r.C,
                       nblk * L, r.W);
  }
}

template <class S>
void backward(const Shape& s, const Pointers<S>& p, void* scratch, int64_t begin, int64_t end) {
  using T = sv::compute_t<S>;
  using V = sv::Vec<T>;
  constexpr int L = V::N;
  constexpr bool half = !sv::Io<S>::kNative;
  Scratch<T, L> sc;
  carve(s, true, half, static_cast<char*>(scratch), &sc);
  const int64_t C = s.C, H = s.H, W = s.W, HW = H * W;
  const bool need_f = p.grad_features != nullptr, need_d = p.grad_disparity != nullptr;
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, b = item / H;
    const S* disp = p.disparity + item * W;
    const Rows<T> r{C, W, HW, (b * C * H + y) * W, s.B * C * HW, true};
    // The disparity gradient's sums (over channel groups, in T; 16-bit: in the scratch).
    T* gd = nullptr;
    if constexpr (half) {
      gd = need_d ? sc.gd : nullptr;
    } else {
      gd = need_d ? p.grad_disparity + item * W : nullptr;
    }
    if constexpr (Tune::blocks) {
      plan_row_blocks<V>(s, disp, sc.plan, static_cast<S*>(nullptr),
                         static_cast<TapBlock<V>*>(sc.taps));
      const TapBlock<V>* taps = static_cast<const TapBlock<V>*>(sc.taps);
      const int64_t ncv = channel_vector_row<V>(taps, W / L, Tune::cv_share_backward) ? C / L * L : 0;
      if (need_f && ncv < C) {
        plan_csr(sc.plan, W, sc.csr);
        plan_target_blocks<L>(sc.csr, W, sc.wins, sc.slots);
      }
      const bool nt = need_f && streams<S, L>(s, p.grad_features);
      if (C == 0 && gd) std::memset(gd, 0, W * sizeof(T));
      // Groups in channel order: each disparity-gradient lane sums c = 0, 1, ... in turn.
      for (int64_t c0 = 0; c0 < ncv; c0 += L) {
        const Rows<T> rg{L, W, HW, r.start + c0 * HW, r.size, c0 == 0};
        backward_cv<V>(rg, sc, p, gd, next_group(s, item, end, c0 + L));
      }
      for (int64_t c0 = ncv; c0 < C; c0 += kGroup) {
        const Rows<T> rg{C - c0 < kGroup ? C - c0 : kGroup, W, HW, r.start + c0 * HW, r.size,
                         c0 == 0};
        if (nt) {
          backward_row_simd<V, true>(rg, sc, p, gd);
        } else {
          backward_row_simd<V, false>(rg, sc, p, gd);
        }
      }
    } else {
      plan_row(s, disp, sc.plan, static_cast<S*>(nullptr));
      if (need_f) plan_csr(sc.plan, W, sc.csr);
      if (need_d) slope_lanes(r, sc.plan, p.features, p.grad_out, gd, 0, W);
      for (int64_t c = 0; need_f && c < C; ++c) {
        const int64_t row = r.start + c * HW;
        scatter_range(sc.csr, p.grad_out + row, p.grad_features + row, 0, W);
      }
    }
    if constexpr (half) {
      if (need_d) sv::convert_n(gd, p.grad_disparity + item * W, W);
    }
  }
  fence_streams();
}

const Kernels table = {
    scratch_bytes,     forward<float>,        forward<double>,      forward<bf16>,
    forward<fp16>,     backward<float>,       backward<double>,     backward<bf16>,
    backward<fp16>,
};

}  // namespace
}  // namespace ES_ISA_NS

ES_DEFINE_KERNEL_TABLE(ES_ISA_NS::table)

}  // namespace disparity_warp
}  // namespace edgestereo
