// The correlation algorithm, included once per ISA by kernel_<isa>.cpp inside an
// ISA-specific namespace (ES_ISA_NS), after that file's `#pragma GCC target` and
// its vector helpers (ES_SIMD_NS: csrc/simd/<isa>.h).
//
// Layout: rows in SIMD lanes. N rows of the flattened (b, y) index form a row
// block; every operand is packed as vectors of those N rows, one vector per
// (column, channel) or (column, displacement), so that
//     out[k][x] = sum_c PL[x][c] * PR[x - d_k][c]
// is a sum of element-wise products of whole vectors: aligned full loads, no
// shuffles and no wasted lanes in the inner loops. Transposes happen only when
// packing the inputs and unpacking the results.
//
// Stride S > 1 splits each x chunk into S residue classes x = xb + S q; in class
// coordinates the displacements are 0..D-1 with stride 1 (d_k = min + S k pairs
// column q of left with column q - k of right, offset by min), so the compute
// kernels only ever see stride 1.
//
// Work items are (group, row block, x chunk) [backward: and which gradient]; each
// writes a disjoint part of the output with a fixed summation order, so results
// are bitwise the same for any thread count.
#ifndef ES_ISA_NS
#error "include through kernel_<isa>.cpp"
#endif

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>

#include "correlation1d/kernel.h"

namespace edgestereo {
namespace correlation1d {
namespace ES_ISA_NS {
namespace {

// Section timing hook for the standalone profiling harness; a no-op here.
#ifndef ES_PROF
#define ES_PROF(slot, ...) __VA_ARGS__
#endif

namespace simd_isa = ::edgestereo::simd::ES_SIMD_NS;
using Tiles = simd_isa::Tiles;

inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }
inline int64_t max64(int64_t a, int64_t b) { return a > b ? a : b; }
inline int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }
inline int64_t round_up(int64_t a, int64_t b) { return ceil_div(a, b) * b; }
inline int64_t clamp64(int64_t v, int64_t lo, int64_t hi) { return v < lo ? lo : v > hi ? hi : v; }

// Channels are processed in blocks of KC in {32, 16, 8, 4} (a compile-time column
// pitch for the kernels); a block's channels past the group's end are zero.
constexpr int64_t kMaxKC = 32;
inline int64_t block_kc(int64_t remaining) {
  return remaining >= 32 ? 32 : remaining >= 16 ? 16 : remaining >= 8 ? 8 : 4;
}
// Column pitch in vectors: odd, so the N stores of one transpose (and the
// columns one tile reads) fall into different L1 sets.
inline int64_t col_pitch(int64_t kc) { return kc + 1; }

// Per-call scratch, 64-byte aligned and zeroed (padding lanes read by the
// transposes must hold finite values).
template <class T>
struct Scratch {
  T* ptr = nullptr;
  explicit Scratch(int64_t elems) {
    const size_t bytes = static_cast<size_t>(round_up(max64(elems, 1) * int64_t(sizeof(T)), 64));
    ptr = static_cast<T*>(std::aligned_alloc(64, bytes));
    if (ptr == nullptr) throw std::bad_alloc();
    std::memset(ptr, 0, bytes);
  }
  ~Scratch() { std::free(ptr); }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
};

// How the work is cut: row blocks of N rows of the flattened (b, y) index, x chunks
// of `xc` columns (sized so one item's packed data stays in L2).
struct Plan {
  int64_t N, rows, nrb, xc, nch, nwhich, items;
};

Plan make_plan(const Shape& s, int64_t N, int64_t xn_max, int64_t nwhich) {
  Plan p;
  p.N = N;
  p.rows = s.B * s.H;
  p.nrb = ceil_div(p.rows, N);
  // Chunks are whole multiples of N columns per residue class (aligned stores).
  const int64_t unit = N * s.stride;
  const int64_t xc_max = max64(unit, xn_max / N * N * s.stride);
  p.nch = ceil_div(s.W, xc_max);
  p.xc = round_up(ceil_div(s.W, p.nch), unit);
  p.nch = ceil_div(s.W, p.xc);
  p.nwhich = nwhich;
  p.items = s.G * p.nrb * p.nch * nwhich;
  return p;
}

// Forward per-item working set, in vectors: TB (Dp x Xn) + PL (Xn x CP) + PR ((Xn + Dp) x CP).
template <class T>
Plan forward_plan(const Shape& s) {
  using V = simd_isa::Vec<T>;
  const int64_t vbytes = V::N * int64_t(sizeof(T));
  const int64_t Dp = round_up(s.D, Tiles::fwd_td), CP = col_pitch(block_kc(s.C / s.G));
  const int64_t budget = Tiles::cache_budget / vbytes;
  int64_t xn_max = (budget - Dp * CP) / (Dp + 2 * CP);
#ifdef ES_FWD_XN
  xn_max = ES_FWD_XN;
#endif
  return make_plan(s, V::N, xn_max, 1);
}

// Backward per-item working set: G packed (Xn x D) + window ((Xn + D) x CP) + result (KC x Xn).
template <class T>
Plan backward_plan(const Shape& s, int64_t nwhich) {
  using V = simd_isa::Vec<T>;
  const int64_t vbytes = V::N * int64_t(sizeof(T));
  const int64_t KC = block_kc(s.C / s.G), CP = col_pitch(KC);
  const int64_t budget = Tiles::cache_budget / vbytes;
  int64_t xn_max = (budget - s.D * CP) / (s.D + 1 + CP + KC);
#ifdef ES_BWD_XN
  xn_max = ES_BWD_XN;
#endif
  return make_plan(s, V::N, xn_max, nwhich);
}

int64_t forward_items(const Shape& s, int64_t elem_size) {
  return elem_size == 8 ? forward_plan<double>(s).items : forward_plan<float>(s).items;
}

// Backward items count both gradients; the kernel skips the items of a gradient
// that is not wanted (its pointer is null), so the count does not depend on it.
int64_t backward_items(const Shape& s, int64_t elem_size) {
  return elem_size == 8 ? backward_plan<double>(s, 2).items : backward_plan<float>(s, 2).items;
}

// The N rows of one row block: pointer to element (c = 0 | k = 0, x = 0) of each
// row for a [B, Cx, H, W] tensor whose group g starts at channel g * cg; null for
// the rows past the end (they read as 0 and are never written).
template <class T, class P>
int64_t row_pointers(const Shape& s, int64_t N, int64_t rb, P* base, int64_t cx, int64_t c0,
                     P** rows) {
  const int64_t r0 = rb * N, nr = min64(N, s.B * s.H - r0);
  for (int64_t l = 0; l < N; ++l) {
    if (l < nr) {
      const int64_t b = (r0 + l) / s.H, y = (r0 + l) % s.H;
      rows[l] = base + ((b * cx + c0) * s.H + y) * s.W;
    } else {
      rows[l] = nullptr;
    }
  }
  return nr;
}

// Packs nq columns: vector q (at dst + q * pitch) holds, in lane l, row l at
// position pos0 + S * q (+ off), or 0 where that position is outside [lo, hi) or
// the row does not exist. Reads nothing outside [lo, hi) of any row. pf != 0:
// prefetch the same positions at off + pf (the plane packed next), which hides
// the memory latency of these short strided row segments.
template <class T>
void pack(const T* const* rows, int64_t nr, int64_t off, int64_t pos0, int64_t S, int64_t lo,
          int64_t hi, int64_t nq, T* dst, int64_t pitch, int64_t pf = 0) {
  using V = simd_isa::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N;
  for (int64_t q = 0; q < nq; q += N) {
    const int64_t n = min64(N, nq - q);
    const int64_t p = pos0 + S * q;
    R v[N];
    if (S == 1) {
      const int a = static_cast<int>(clamp64(lo - p, 0, N));
      const int b = static_cast<int>(clamp64(hi - p, 0, N));
      if (a >= b) {
        for (int64_t e = 0; e < n; ++e) V::store(dst + (q + e) * pitch, V::zero());
        continue;
      }
      if (a == 0 && b == N && nr == N) {
        for (int l = 0; l < N; ++l) v[l] = V::loadu(rows[l] + off + p);
        if (pf != 0)
          for (int l = 0; l < N; ++l) __builtin_prefetch(rows[l] + off + pf + p, 0, 2);
      } else {
        for (int l = 0; l < N; ++l)
          v[l] = l < nr ? V::load_part(rows[l] + off, p, a, b) : V::zero();
      }
    } else {
      alignas(64) T t[N];
      for (int l = 0; l < N; ++l) {
        for (int e = 0; e < N; ++e) {
          const int64_t x = p + S * e;
          t[e] = (l < nr && x >= lo && x < hi) ? rows[l][off + x] : T(0);
        }
        v[l] = V::load(t);
      }
    }
    V::transpose(v);
    for (int64_t e = 0; e < n; ++e) V::store(dst + (q + e) * pitch, v[e]);
  }
}

// Unpacks nq columns of a [.][q] result row (src + q vectors, zero-padded to a
// multiple of N): out row l, position pos0 + S * q (q < nq) = scale * value, and
// 0 for the lanes whose position is outside [vlo, vhi).
template <class T>
void unpack(const T* src, int64_t nq, T scale, T* const* rows, int64_t nr, int64_t off,
            int64_t pos0, int64_t S, int64_t vlo, int64_t vhi) {
  using V = simd_isa::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N;
  const R sv = V::set1(scale);
  for (int64_t q = 0; q < nq; q += N) {
    const int n = static_cast<int>(min64(N, nq - q));
    const int64_t p = pos0 + S * q;
    R v[N];
    for (int e = 0; e < N; ++e) v[e] = V::load(src + (q + e) * N);
    V::transpose(v);
    if (S == 1) {
      const int a = static_cast<int>(clamp64(vlo - p, 0, n));
      const int b = static_cast<int>(clamp64(vhi - p, a, n));
      for (int64_t l = 0; l < nr; ++l) {
        R o = V::mul(v[l], sv);
        if (a != 0 || b != N) o = V::keep(o, a, b);
        T* dst = rows[l] + off + p;
        if (n < N)
          V::store_part(rows[l] + off, p, o, 0, n);
        else if ((reinterpret_cast<uintptr_t>(dst) & (sizeof(R) - 1)) == 0)
          V::stream(dst, o);  // results are written once: skip the read-for-ownership
        else
          V::storeu(dst, o);
      }
    } else {
      alignas(64) T t[N];
      for (int64_t l = 0; l < nr; ++l) {
        V::store(t, V::mul(v[l], sv));
        for (int e = 0; e < n; ++e) {
          const int64_t x = p + S * e;
          rows[l][off + x] = (x >= vlo && x < vhi) ? t[e] : T(0);
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Forward. One call: a column of `ndt` displacement tiles for the x tile at `pl`.
// acc[i][t] (x0 + i, k0 + t) += PL[x0 + i][c] * PR[x0 + i - k0 - t][c]; the PR
// column for m = i - t + TD - 1 is pr + m * CP (pr: m = 0 of the first d tile).
// TB[k][x] (pitch tbp vectors) receives the sums (ADD: adds to what is there).
template <class T, int KC, bool ADD>
void fwd_dtiles(const T* pl, const T* pr, int64_t ndt, T* tb, int64_t tbp) {
  using V = simd_isa::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N, TX = Tiles::fwd_tx, TD = Tiles::fwd_td;
  constexpr int64_t CPn = (KC + 1) * N;
  for (int64_t dt = 0; dt < ndt; ++dt) {
    R acc[TX][TD];
    for (int i = 0; i < TX; ++i)
      for (int t = 0; t < TD; ++t) acc[i][t] = V::zero();
    const T* a = pl;
    const T* b = pr;
#pragma GCC unroll 2
    for (int c = 0; c < KC; ++c) {
      R l[TX];
      for (int i = 0; i < TX; ++i) l[i] = V::load(a + i * CPn);
      for (int m = 0; m < TX + TD - 1; ++m) {
        const R r = V::load(b + m * CPn);
        for (int i = 0; i < TX; ++i) {
          const int t = i - m + TD - 1;
          if (t >= 0 && t < TD) acc[i][t] = V::fmadd(l[i], r, acc[i][t]);
        }
      }
      a += N;
      b += N;
    }
    for (int i = 0; i < TX; ++i) {
      for (int t = 0; t < TD; ++t) {
        T* q = tb + (t * tbp + i) * N;
        V::store(q, ADD ? V::add(acc[i][t], V::load(q)) : acc[i][t]);
      }
    }
    pr -= TD * CPn;
    tb += TD * tbp * N;
  }
}

// All tiles of one channel block: x tiles inside blocks of kDB displacement
// tiles, so the x tile's PL columns and the block's PR window stay in L1. Tiles
// whose PR columns all lie off the row (right position rpos0 + S * column outside
// [0, W)) are skipped: their outputs are all 0 and the unpacking writes 0 there.
template <class T, int KC>
void fwd_block(const T* PL, const T* PR, T* TB, int64_t tbp, int64_t Xp, int64_t Dp, bool first,
               int64_t rpos0, int64_t S, int64_t W) {
  using V = simd_isa::Vec<T>;
  constexpr int N = V::N, TX = Tiles::fwd_tx, TD = Tiles::fwd_td;
  constexpr int64_t CPn = (KC + 1) * N, kDB = 2;
  const int64_t ndt = Dp / TD;
  auto useful = [&](int64_t x0, int64_t kt) {
    const int64_t col = x0 - kt * TD - (TD - 1) + Dp - 1;  // first PR column of the tile
    return rpos0 + S * (col + TX + TD - 2) >= 0 && rpos0 + S * col < W;
  };
  for (int64_t kb = 0; kb < ndt; kb += kDB) {
    const int64_t ke = min64(kb + kDB, ndt);
    for (int64_t x0 = 0; x0 < Xp; x0 += TX) {
      int64_t ka = kb, kz = ke;
      while (ka < kz && !useful(x0, ka)) ++ka;
      while (kz > ka && !useful(x0, kz - 1)) --kz;
      if (ka == kz) continue;
      const T* pl = PL + x0 * CPn;
      const T* pr = PR + (x0 - ka * TD - (TD - 1) + Dp - 1) * CPn;
      T* tb = TB + (ka * TD * tbp + x0) * N;
      if (first)
        fwd_dtiles<T, KC, false>(pl, pr, kz - ka, tb, tbp);
      else
        fwd_dtiles<T, KC, true>(pl, pr, kz - ka, tb, tbp);
    }
  }
}

template <class T>
void forward(const Shape& s, const Pointers<T>& p, int64_t begin, int64_t end) {
  using V = simd_isa::Vec<T>;
  constexpr int N = V::N, TX = Tiles::fwd_tx, TD = Tiles::fwd_td;
  const Plan plan = forward_plan<T>(s);
  const int64_t cg = s.C / s.G, HW = s.H * s.W, W = s.W, S = s.stride, D = s.D;
  const int64_t Dp = round_up(D, TD);
  const int64_t xn_max = ceil_div(plan.xc, S), xp_max = round_up(xn_max, TX);
  const int64_t cp_max = col_pitch(block_kc(cg));
  const int64_t tbp = round_up(xp_max, N) | 1;
  Scratch<T> PL(xp_max * cp_max * N), PR((xp_max + Dp - 1) * cp_max * N), TB(Dp * tbp * N);
  const T scale = T(1) / T(cg);
  const T* lrow[N];
  const T* rrow[N];
  T* orow[N];
  for (int64_t item = begin; item < end; ++item) {
    const int64_t ch = item % plan.nch, rb = (item / plan.nch) % plan.nrb;
    const int64_t g = item / (plan.nch * plan.nrb);
    const int64_t nr = row_pointers<T>(s, N, rb, p.left, s.C, g * cg, lrow);
    row_pointers<T>(s, N, rb, p.right, s.C, g * cg, rrow);
    row_pointers<T>(s, N, rb, p.out, s.G * D, g * D, orow);
    const int64_t X0 = ch * plan.xc, X1 = min64(W, X0 + plan.xc);
    for (int64_t r = 0; r < S && X0 + r < X1; ++r) {
      const int64_t xb = X0 + r, Xn = ceil_div(X1 - xb, S), Xp = round_up(Xn, TX);
      const int64_t rpos0 = xb - s.min_disp - S * (Dp - 1);  // right position of PR column 0
      for (int64_t c0 = 0; c0 < cg;) {
        const int64_t KC = block_kc(cg - c0), kcv = min64(KC, cg - c0), CPn = col_pitch(KC) * N;
        for (int64_t c = 0; c < KC; ++c) {
          if (c < kcv) {
            const int64_t pf = c0 + c + 1 < cg ? HW : 0;
            ES_PROF(0, pack(lrow, nr, (c0 + c) * HW, xb, S, 0, W, Xp, PL.ptr + c * N, CPn, pf));
            ES_PROF(1, pack(rrow, nr, (c0 + c) * HW, rpos0, S, 0, W, Xp + Dp - 1, PR.ptr + c * N,
                            CPn, pf));
          } else {
            for (int64_t q = 0; q < Xp; ++q) V::store(PL.ptr + q * CPn + c * N, V::zero());
            for (int64_t q = 0; q < Xp + Dp - 1; ++q)
              V::store(PR.ptr + q * CPn + c * N, V::zero());
          }
        }
        const bool first = c0 == 0;
        ES_PROF(2, switch (KC) {
          case 32: fwd_block<T, 32>(PL.ptr, PR.ptr, TB.ptr, tbp, Xp, Dp, first, rpos0, S, W); break;
          case 16: fwd_block<T, 16>(PL.ptr, PR.ptr, TB.ptr, tbp, Xp, Dp, first, rpos0, S, W); break;
          case 8: fwd_block<T, 8>(PL.ptr, PR.ptr, TB.ptr, tbp, Xp, Dp, first, rpos0, S, W); break;
          default: fwd_block<T, 4>(PL.ptr, PR.ptr, TB.ptr, tbp, Xp, Dp, first, rpos0, S, W); break;
        });
        c0 += kcv;
      }
      // out[k][x] for x in the chunk; 0 where x - d_k falls outside [0, W).
      for (int64_t k = 0; k < D; ++k) {
        const int64_t d = s.min_disp + k * S;
        ES_PROF(3, unpack(TB.ptr + k * tbp * N, Xn, scale, orow, nr, k * HW, xb, S, max64(0, d),
                          min64(W, W + d)));
      }
    }
  }
  simd_isa::stream_fence();
}

// ---------------------------------------------------------------------------
// Backward. grad_left[x][c] = sum_k G[x][k] * R[x - d_k][c] and
// grad_right[j][c] = sum_k G[j + d_k][k] * L[j + d_k][c] share one kernel: a tile
// of TX positions x0 + i by TC channels runs over the window columns m of the
// band, m in [0, D + TX - 1); tile row i pairs column m with displacement
//   DIR < 0 (grad_left):  k = m + i - (TX - 1), column x0 + TX - 1 + D - 1 - m;
//   DIR > 0 (grad_right): k = m - i,            column x0 + m.
// Gp[q][k] (pitch gp vectors) is the packed gradient, W[col][c] (pitch KC + 1) the
// packed window (window column col is position wpos0 + S * col); the sums go to
// OUT[c][q] (pitch outp vectors). Columns off the row contribute 0 (Gp is 0 for
// those pairs) and are skipped.
template <class T, int KC, int DIR>
struct BwdTile {
  using V = simd_isa::Vec<T>;
  using R = typename V::R;
  static constexpr int N = V::N, TX = Tiles::bwd_tx, TC = Tiles::bwd_tc;
  static constexpr int64_t CPn = (KC + 1) * N;
  // Row i of the tile pairs window column m with displacement m + off(i).
  static constexpr int64_t off(int i) { return DIR < 0 ? i - (TX - 1) : -i; }

  R acc[TX][TC];
  const T* Gp;
  int64_t gp, x0;

  // One band column for rows [LO, HI) (the rows whose displacement is valid).
  template <int LO, int HI>
  void step(const T* cp, int64_t m) {
    R cv[TC];
    for (int c = 0; c < TC; ++c) cv[c] = V::load(cp + c * N);
    for (int i = LO; i < HI; ++i) {
      const R g = V::load(Gp + ((x0 + i) * gp + m + off(i)) * N);
      for (int c = 0; c < TC; ++c) acc[i][c] = V::fmadd(g, cv[c], acc[i][c]);
    }
  }
  // The ramps at the band ends, where only some rows are valid; u = m
  // (ramp in, m < TX - 1) or m - D (ramp out, 0 <= u < TX - 1).
  template <int U = 0>
  void ramp_in(const T* cp, int64_t m) {
    if constexpr (U < TX - 1) {
      if (m != U) return ramp_in<U + 1>(cp, m);
      if constexpr (DIR < 0) step<TX - 1 - U, TX>(cp, m); else step<0, U + 1>(cp, m);
    }
  }
  template <int U = 0>
  void ramp_out(const T* cp, int64_t m, int64_t u) {
    if constexpr (U < TX - 1) {
      if (u != U) return ramp_out<U + 1>(cp, m, u);
      if constexpr (DIR < 0) step<0, TX - 1 - U>(cp, m); else step<U + 1, TX>(cp, m);
    }
  }
  // Both ends at once (D < TX - 1): test every row.
  void checked(const T* cp, int64_t m, int64_t D) {
    R cv[TC];
    for (int c = 0; c < TC; ++c) cv[c] = V::load(cp + c * N);
    for (int i = 0; i < TX; ++i) {
      const int64_t k = m + off(i);
      if (k < 0 || k >= D) continue;
      const R g = V::load(Gp + ((x0 + i) * gp + k) * N);
      for (int c = 0; c < TC; ++c) acc[i][c] = V::fmadd(g, cv[c], acc[i][c]);
    }
  }
};

template <class T, int KC, int DIR>
void bwd_tiles(const T* Gp, int64_t gp, const T* Wn, int64_t x0, int64_t D, T* out, int64_t outp,
               int64_t wpos0, int64_t S, int64_t W) {
  using Tile = BwdTile<T, KC, DIR>;
  using V = typename Tile::V;
  using R = typename Tile::R;
  constexpr int N = Tile::N, TX = Tile::TX, TC = Tile::TC;
  constexpr int64_t CPn = Tile::CPn;
  // Columns on the row: position wpos0 + S * col(m) in [0, W).
  const int64_t c_at0 = DIR < 0 ? x0 + TX - 1 + D - 1 : x0;  // col(0); col(m) = c_at0 + DIR * m
  auto on_row = [&](int64_t m) {
    const int64_t pos = wpos0 + S * (c_at0 + DIR * m);
    return pos >= 0 && pos < W;
  };
  int64_t ma = 0, mb = D + TX - 1;
  while (ma < mb && !on_row(ma)) ++ma;
  while (mb > ma && !on_row(mb - 1)) --mb;
  const int64_t s0 = max64(TX - 1, ma), s1 = min64(D, mb);  // [s0, s1): every row valid
  Tile t;
  t.Gp = Gp, t.gp = gp, t.x0 = x0;
  for (int64_t ct = 0; ct < KC / TC; ++ct) {
    for (int i = 0; i < TX; ++i)
      for (int c = 0; c < TC; ++c) t.acc[i][c] = V::zero();
    const T* col0 = Wn + (ct * TC + c_at0 * (KC + 1)) * N;  // column of m = 0
    int64_t m = ma;
    if (s1 < s0) {
      for (; m < mb; ++m) t.checked(col0 + DIR * m * CPn, m, D);
    } else {
      for (; m < s0; ++m) t.ramp_in(col0 + DIR * m * CPn, m);
      const T* g[TX];
      for (int i = 0; i < TX; ++i) g[i] = Gp + ((x0 + i) * gp + s0 + Tile::off(i)) * N;
      const T* cp = col0 + DIR * s0 * CPn;
      for (; m < s1; ++m) {
        R cv[TC];
        for (int c = 0; c < TC; ++c) cv[c] = V::load(cp + c * N);
        for (int i = 0; i < TX; ++i) {
          const R gv = V::load(g[i]);
          g[i] += N;
          for (int c = 0; c < TC; ++c) t.acc[i][c] = V::fmadd(gv, cv[c], t.acc[i][c]);
        }
        cp += DIR * CPn;
      }
      for (; m < mb; ++m) t.ramp_out(col0 + DIR * m * CPn, m, m - D);
    }
    for (int c = 0; c < TC; ++c)
      for (int i = 0; i < TX; ++i) V::store(out + ((ct * TC + c) * outp + x0 + i) * N, t.acc[i][c]);
  }
}

// Window geometry of one backward block: column col is position wpos0 + S * col.
struct Band {
  int64_t Xp, D, wpos0, S, W;
};

template <class T, int KC, int DIR>
void bwd_block(const T* Gp, int64_t gp, const T* Wn, const Band& b, T* out, int64_t outp) {
  for (int64_t x0 = 0; x0 < b.Xp; x0 += Tiles::bwd_tx)
    bwd_tiles<T, KC, DIR>(Gp, gp, Wn, x0, b.D, out, outp, b.wpos0, b.S, b.W);
}

template <class T, int DIR>
void bwd_dispatch(int64_t KC, const T* Gp, int64_t gp, const T* Wn, const Band& b, T* out,
                  int64_t outp) {
  switch (KC) {
    case 32: bwd_block<T, 32, DIR>(Gp, gp, Wn, b, out, outp); break;
    case 16: bwd_block<T, 16, DIR>(Gp, gp, Wn, b, out, outp); break;
    case 8: bwd_block<T, 8, DIR>(Gp, gp, Wn, b, out, outp); break;
    default: bwd_block<T, 4, DIR>(Gp, gp, Wn, b, out, outp); break;
  }
}

template <class T>
void backward(const Shape& s, const Pointers<T>& p, int64_t begin, int64_t end) {
  using V = simd_isa::Vec<T>;
  constexpr int N = V::N, TX = Tiles::bwd_tx;
  const Plan plan = backward_plan<T>(s, 2);
  const int64_t cg = s.C / s.G, HW = s.H * s.W, W = s.W, S = s.stride, D = s.D;
  const int64_t xn_max = ceil_div(plan.xc, S), xp_max = round_up(xn_max, TX);
  const int64_t kc_max = block_kc(cg), cp_max = col_pitch(kc_max);
  const int64_t gp = D | 1, outp = round_up(xp_max, N) | 1;
  Scratch<T> GP(xp_max * gp * N), WIN((xp_max + D - 1) * cp_max * N), OUT(kc_max * outp * N);
  const T scale = T(1) / T(cg);
  const T* grow[N];
  const T* wrow[N];
  T* orow[N];
  for (int64_t item = begin; item < end; ++item) {
    const int64_t ch = item % plan.nch, rb = (item / plan.nch) % plan.nrb;
    const int64_t g = (item / (plan.nch * plan.nrb)) % s.G;
    const bool left = item / (plan.nch * plan.nrb * s.G) == 0;
    T* grad = left ? p.grad_left : p.grad_right;
    if (grad == nullptr) continue;
    const int64_t nr = row_pointers<T>(s, N, rb, p.grad_out, s.G * D, g * D, grow);
    row_pointers<T>(s, N, rb, left ? p.right : p.left, s.C, g * cg, wrow);
    row_pointers<T>(s, N, rb, grad, s.C, g * cg, orow);
    const int64_t X0 = ch * plan.xc, X1 = min64(W, X0 + plan.xc);
    for (int64_t r = 0; r < S && X0 + r < X1; ++r) {
      const int64_t xb = X0 + r, Xn = ceil_div(X1 - xb, S), Xp = round_up(Xn, TX);
      // Packed gradient, [q][k]: grad_left reads G[k][xb + S q] (0 where the pair
      // (x, x - d_k) is off the row); grad_right reads G[k][xb + min + S (q + k)].
      for (int64_t k = 0; k < D; ++k) {
        const int64_t d = s.min_disp + k * S;
        const int64_t pf = k + 1 < D ? HW : 0;
        if (left)
          ES_PROF(4, pack(grow, nr, k * HW, xb, S, max64(0, d), min64(W, W + d), Xp,
                          GP.ptr + k * N, gp * N, pf));
        else
          ES_PROF(4, pack(grow, nr, k * HW, xb + s.min_disp + S * k, S, 0, W, Xp,
                          GP.ptr + k * N, gp * N, pf + (pf ? S : 0)));
      }
      // Window columns: grad_left right[xb - min + S (col - (D - 1))], grad_right left[xb + min + S col].
      const int64_t wpos0 = left ? xb - s.min_disp - S * (D - 1) : xb + s.min_disp;
      for (int64_t c0 = 0; c0 < cg;) {
        const int64_t KC = block_kc(cg - c0), kcv = min64(KC, cg - c0), CPn = col_pitch(KC) * N;
        for (int64_t c = 0; c < KC; ++c) {
          if (c < kcv) {
            const int64_t pf = c0 + c + 1 < cg ? HW : 0;
            ES_PROF(5, pack(wrow, nr, (c0 + c) * HW, wpos0, S, 0, W, Xp + D - 1, WIN.ptr + c * N,
                            CPn, pf));
          } else {
            for (int64_t q = 0; q < Xp + D - 1; ++q) V::store(WIN.ptr + q * CPn + c * N, V::zero());
          }
        }
        const Band band{Xp, D, wpos0, S, W};
        if (left)
          ES_PROF(6, bwd_dispatch<T, -1>(KC, GP.ptr, gp, WIN.ptr, band, OUT.ptr, outp));
        else
          ES_PROF(6, bwd_dispatch<T, 1>(KC, GP.ptr, gp, WIN.ptr, band, OUT.ptr, outp));
        for (int64_t c = 0; c < kcv; ++c)
          ES_PROF(7, unpack(OUT.ptr + c * outp * N, Xn, scale, orow, nr, (c0 + c) * HW, xb, S, 0, W));
        c0 += kcv;
      }
    }
  }
  simd_isa::stream_fence();
}

}  // namespace

extern const Kernels kernels = {
    forward_items, backward_items, forward<float>, forward<double>, backward<float>, backward<double>,
};

}  // namespace ES_ISA_NS
}  // namespace correlation1d
}  // namespace edgestereo
