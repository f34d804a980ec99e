// The correlation algorithm on the SIMD layer (csrc/simd/simd.h), compiled once per
// path by csrc/simd/kernels_<isa>.cpp inside that path's namespace (ES_ISA_NS).
//
// One work item is one image row (b, y) of one channel group, so items write
// disjoint outputs with a fixed summation order: results are bitwise the same for
// any thread count. Each item works on plain copies of its rows (L2-resident,
// copied with a software prefetch a few channels ahead). Stride S > 1
// splits a row into S residue classes x = r + S x'; in class coordinates the
// displacements are k = 0..D-1 with stride 1 (x' pairs with right column
// j' = x' - k, at position r - min + S j'). Only the displacements with some
// pair on the row (d in (-W, W)) are computed; the other planes are 0.
//
// Vectors run over N consecutive x. With the right value broadcast, one FMA per
// channel serves a whole diagonal of the (x, k) band:
//     acc_t[l] += left[c][x0 + l] * right[c][x0 - t]      (lane l <-> k = l + t)
// so the inner loops are an aligned load plus broadcast FMAs (no unaligned
// loads, no shuffles); the price is N - 1 extra diagonals at the band ends. The
// output is read back along the diagonals with gathers from a small L1 buffer.
// Narrow bands (small D, see narrow_band) skip the diagonals: unaligned loads of
// the shifted rows, every lane useful. Lanes whose pair falls outside the band
// or the row never take part (masked at the band ends, 0 written where the
// output is outside), so non-finite inputs propagate exactly as in the reference.
//
// The backward puts the channels in the lanes instead (see backward_lanes): from
// channel-transposed row copies, a broadcast gradient value times an aligned
// row of channels, a register window sliding along the band, and a transposing
// store of the results; no diagonal waste, no gathers, no masks.
//
// Storage E (float, double, bf16, fp16) is what the tensors hold; T = compute_t<E> is
// what the row copies and every sum are in (float for the 16-bit types). The row
// copies convert exactly (stage_row, pack) and each output element is rounded once
// where it is stored (store_lanes, sv::Io<E>): a 16-bit result is the float32
// kernel's result on the converted inputs, rounded once.
#ifndef ES_ISA_NS
#error "include through csrc/simd/ops.h"
#endif

#include "correlation1d/kernel.h"

namespace edgestereo {
namespace correlation1d {
namespace ES_ISA_NS {
namespace {

namespace sv = ::edgestereo::simd::ES_ISA_NS;
#include "correlation1d/tuning.h"
using Tune = Tuning<sv::kIsa>;

constexpr int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }
constexpr int64_t max64(int64_t a, int64_t b) { return a > b ? a : b; }
inline int64_t clamp64(int64_t v, int64_t lo, int64_t hi) { return v < lo ? lo : v > hi ? hi : v; }
inline int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }  // a >= 0, b > 0
inline int64_t round_up(int64_t a, int64_t b) { return ceil_div(a, b) * b; }
// Floor / ceiling of a / b for any sign of a, b > 0.
inline int64_t floor_div_s(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }
inline int64_t ceil_div_s(int64_t a, int64_t b) { return -floor_div_s(-a, b); }

// A pitch (in elements of one vector of N) whose byte size is an odd multiple
// of 64, so that rows walked at a fixed column fall into different L1 sets.
template <class T>
int64_t odd_pitch(int64_t n, int64_t N) {
  int64_t p = round_up(max64(n, 1), N);
  if ((p * int64_t(sizeof(T)) / 64) % 2 == 0) p += N;
  return p;
}

// Per-thread scratch kept across calls (a fresh allocation per call would be
// faulted in page by page every time), 64-byte aligned; grows, never shrinks.
struct ThreadBuffer {
  void* ptr = nullptr;
  size_t bytes = 0;
  ~ThreadBuffer() { std::free(ptr); }
};
inline void* thread_scratch(size_t bytes) {
  static thread_local ThreadBuffer buf;
  bytes = (bytes + 63) / 64 * 64;
  if (buf.bytes < bytes) {
    std::free(buf.ptr);
    buf.ptr = std::aligned_alloc(64, bytes);
    buf.bytes = buf.ptr ? bytes : 0;
    if (buf.ptr == nullptr) throw std::bad_alloc();
  }
  return buf.ptr;
}

// Carves 64-byte aligned arrays out of one scratch block.
template <class T>
struct Carver {
  int64_t total = 0;  // elements
  int64_t take(int64_t n) {
    const int64_t at = total;
    total += round_up(max64(n, 1), 64 / int64_t(sizeof(T)));
    return at;
  }
};

// dst[q] = src[pos0 + S q] for positions in [lo, hi), 0 elsewhere, q in [0, n)
// (converted to the compute type T).
template <class E, class T>
void stage_row(const E* src, int64_t pos0, int64_t S, int64_t lo, int64_t hi, int64_t n, T* dst) {
  if (S == 1) {
    const int64_t a = clamp64(lo - pos0, 0, n), b = clamp64(hi - pos0, a, n);
    if (a > 0) std::memset(dst, 0, size_t(a) * sizeof(T));
    if (b > a) sv::convert_n(src + pos0 + a, dst + a, b - a);
    if (n > b) std::memset(dst + b, 0, size_t(n - b) * sizeof(T));
  } else {
    for (int64_t q = 0; q < n; ++q) {
      const int64_t x = pos0 + S * q;
      dst[q] = (x >= lo && x < hi) ? sv::to_compute(src[x]) : T(0);
    }
  }
}

// Transposing copy: vector q (at dst + q * pitch) holds, in lane l, row l at
// position pos0 + S * q, or 0 where that position is outside [lo, hi) or the
// row does not exist (l >= nr). Reads nothing outside [lo, hi) of any row.
template <class E, class T>
void pack(const E* const* rows, int64_t nr, int64_t pos0, int64_t S, int64_t lo, int64_t hi,
          int64_t nq, T* dst, int64_t pitch) {
  using V = sv::Vec<T>;
  using Io = sv::Io<E>;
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
        for (int l = 0; l < N; ++l) v[l] = Io::loadu(rows[l] + p);
      } else {
        for (int l = 0; l < N; ++l) v[l] = l < nr ? Io::load_part(rows[l], p, a, b) : V::zero();
      }
    } else {
      alignas(64) T t[N];
      for (int l = 0; l < N; ++l) {
        for (int e = 0; e < N; ++e) {
          const int64_t x = p + S * e;
          t[e] = (l < nr && x >= lo && x < hi) ? sv::to_compute(rows[l][x]) : T(0);
        }
        v[l] = V::load(t);
      }
    }
    V::transpose(v);
    for (int64_t e = 0; e < n; ++e) V::store(dst + (q + e) * pitch, v[e]);
  }
}

// Writes lanes [0, n) of v to row positions pos0 + S * l; a full aligned vector
// with a streaming store when `stream` (results are written once: no read for
// ownership; whether that pays depends on the CPU and the write pattern, see
// tuning.h). Each lane is rounded once to the storage type E.
template <class E>
void store_lanes(E* row, int64_t pos0, int64_t S, typename sv::Io<E>::R v, int n, bool stream) {
  using Io = sv::Io<E>;
  using T = typename Io::T;
  constexpr int N = Io::N;
  if (S == 1) {
    E* dst = row + pos0;
    if (stream && n == N && (reinterpret_cast<uintptr_t>(dst) & (Io::kBytes - 1)) == 0)
      Io::stream(dst, v);
    else if (n == N)
      Io::storeu(dst, v);
    else
      Io::store_part(row, pos0, v, 0, n);
  } else {
    alignas(64) T t[N];
    Io::V::store(t, v);
    for (int l = 0; l < n; ++l) row[pos0 + S * l] = Io::put(t[l]);
  }
}

// Vectors of the storage type E per 64-byte line (at least 1).
template <class E>
constexpr int64_t line_vectors() {
  return max64(1, 64 / (int64_t(sv::Vec<sv::compute_t<E>>::N) * int64_t(sizeof(E))));
}

// Vectors per forward line tile (see fwd_line_tile): a line, or fewer where the path's
// tuning says so (Tune::fwd_line_vectors_max).
template <class E>
constexpr int64_t fwd_line_vectors() {
  return min64(line_vectors<E>(), Tune::fwd_line_vectors_max);
}

// Row (b, y) of plane c of a [B, Cx, H, W] tensor.
template <class P>
P* plane_row(P* base, const Shape& s, int64_t cx, int64_t b, int64_t c, int64_t y) {
  return base + ((b * cx + c) * s.H + y) * s.W;
}

// Prefetches the lines of a row of n elements into L1. The row copies issue it
// a few channels ahead, so that each 1920-byte row does not wait out its own
// memory latency (measured: both row copies of the main size 13.5 -> 11.7 ms on
// one thread; a stand-alone copy of the same rows 8 -> 11-13 GB/s). Prefetching
// the next item's rows during the tiles instead, in any amount or pattern tried,
// slowed the tiles at least as much as it saved.
template <class T>
inline void prefetch_row(const T* row, int64_t n) {
  const char* p = reinterpret_cast<const char*>(row);
  const char* e = reinterpret_cast<const char*>(row + n);
  for (p = reinterpret_cast<const char*>(reinterpret_cast<uintptr_t>(p) & ~uintptr_t(63)); p < e; p += 64)
    __builtin_prefetch(p, 0, 3);
}

int64_t row_items(const Shape& s, int64_t) { return s.G * s.B * s.H; }

// Store policy (Tune, per path): the forward volume (D * G planes, each visited with
// one vector per x vector) and the backward's gradient rows (cg channel rows per
// transposed block) are streamed when the path's tuning says so for that many
// interleaved output streams and the output is far larger than the caches.
template <class E>
bool stream_forward(const Shape& s) {
  const int64_t bytes = s.B * s.G * s.D * s.H * s.W * int64_t(sizeof(E));
  return bytes >= Tune::stream_bytes && s.D >= Tune::stream_fwd_min_planes;
}
template <class E>
bool stream_backward(const Shape& s) {
  const int64_t bytes = s.B * s.C * s.H * s.W * int64_t(sizeof(E));
  return bytes >= Tune::stream_bytes && Tune::stream_bwd;
}

// A narrow band is cheaper without the N - 1 extra diagonals: plain unaligned
// loads of the shifted rows instead of broadcasts (about half the FMA rate, but
// every lane useful, and no gathers nor transposes). The crossover is per ISA
// (Tune::narrow_fwd, measured at the main and residual sizes).
inline bool narrow_band(int64_t D) {
  return D <= Tune::narrow_fwd;
}

// The displacements that pair some x with a column on the row, d_k in (-W, W):
// k in [k0, k0 + D). The others give all-zero output planes and take no part in
// the gradients; leaving them out bounds the row copies by the row width,
// whatever the displacement range.
struct Live {
  int64_t k0, D, min_disp;
};
inline Live live_band(const Shape& s) {
  const int64_t k0 = max64(0, floor_div_s(-s.W - s.min_disp, s.stride) + 1);
  const int64_t k1 = min64(s.D, ceil_div_s(s.W - s.min_disp, s.stride));
  return Live{k0, max64(k1 - k0, 0), s.min_disp + k0 * s.stride};
}

// Zeroes row (b, y) of planes [c0, c1) of a [B, Cx, H, W] tensor.
template <class T>
void zero_rows(T* base, const Shape& s, int64_t cx, int64_t b, int64_t c0, int64_t c1, int64_t y) {
  for (int64_t c = c0; c < c1; ++c) std::memset(plane_row(base, s, cx, b, c, y), 0, size_t(s.W) * sizeof(T));
}

// ---------------------------------------------------------------------------
// Forward. ls = left row copy at x0, rs = right row copy at j' = x0 - t0
// (pitches lp, rp); for i < TT:
//   broadcast (diagonals):     acc_{t0+i}[l] = sum_c ls[c][l] * rs[c][-i]
//   DIRECT (narrow band, rows): acc_{k0+i}[l] = sum_c ls[c][l] * rs[c][l - i]
template <class T, int TT, bool DIRECT>
void fwd_tile(const T* ls, int64_t lp, const T* rs, int64_t rp, int64_t cg, T* sb) {
  using V = sv::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N;
  R acc[TT];
#pragma GCC unroll 32
  for (int i = 0; i < TT; ++i) acc[i] = V::zero();
  for (int64_t c = 0; c < cg; ++c) {
    // The rows of the channel 4 ahead: the per-load stride prefetchers do not
    // follow 29 loads that each jump a row per iteration (76% -> 88% of peak).
    __builtin_prefetch(ls + 4 * lp);
    __builtin_prefetch(rs + 4 * rp - (TT - 1));
    __builtin_prefetch(rs + 4 * rp + (DIRECT ? N - 1 : 0));
    const R l = V::load(ls);
    if (DIRECT) {
#pragma GCC unroll 32
      for (int i = 0; i < TT; ++i) acc[i] = V::fmadd(l, V::loadu(rs - i), acc[i]);
    } else {
#pragma GCC unroll 32
      for (int i = 0; i < TT; ++i) acc[i] = V::fmadd(l, V::bcast(rs - i), acc[i]);
    }
    ls += lp;
    rs += rp;
  }
#pragma GCC unroll 32
  for (int i = 0; i < TT; ++i) V::store(sb + i * N, acc[i]);
}

template <class T>
using FwdTileFn = void (*)(const T*, int64_t, const T*, int64_t, int64_t, T*);

template <class T, int TT>
FwdTileFn<T> fwd_tile_for(bool direct) {
  if constexpr (TT <= Tune::fwd_tt) return direct ? &fwd_tile<T, TT, true> : &fwd_tile<T, TT, false>;
  return nullptr;
}

template <class T>
FwdTileFn<T> pick_fwd_tile(int64_t tt, bool direct) {
  switch (tt) {
    case 2: return fwd_tile_for<T, 2>(direct);
    case 4: return fwd_tile_for<T, 4>(direct);
    case 6: return fwd_tile_for<T, 6>(direct);
    case 8: return fwd_tile_for<T, 8>(direct);
    case 10: return fwd_tile_for<T, 10>(direct);
    case 12: return fwd_tile_for<T, 12>(direct);
    case 14: return fwd_tile_for<T, 14>(direct);
    case 16: return fwd_tile_for<T, 16>(direct);
    case 18: return fwd_tile_for<T, 18>(direct);
    case 20: return fwd_tile_for<T, 20>(direct);
    case 22: return fwd_tile_for<T, 22>(direct);
    case 24: return fwd_tile_for<T, 24>(direct);
    case 26: return fwd_tile_for<T, 26>(direct);
    default: return fwd_tile_for<T, 28>(direct);
  }
}

// Direct tile over one output line (Tune::fwd_lines): NV x vectors (one 64-byte
// line of each plane of the storage type E, or fewer: fwd_line_vectors) by TT
// displacements k0 + i, NV TT accumulators, per channel NV aligned left loads and
// NV TT unaligned right loads (vmovaps, vfmadd231ps with a memory operand: on avx2 TT = 7, NV = 2 is 14
// accumulators + 2 left vectors, all 16 registers). Its results go out from the
// registers: to the planes (out + i plane + h N, times scale, streamed or plain)
// where the caller found every lane of the tile inside the row (`out` set), else
// to sb[(i NV + h) N] for the caller's masked emission. No diagonal round trip
// through L1 and no deferred-store bookkeeping: with 8 channels a group
// (group-wise) that bookkeeping cost more than the FMAs.
template <class E, int TT, bool MASK>
void fwd_line_tile(const sv::compute_t<E>* ls, int64_t lp, const sv::compute_t<E>* rs, int64_t rp, int64_t cg,
                   E* out, int64_t plane, int nk, bool stream, typename sv::Vec<sv::compute_t<E>>::R scale,
                   sv::compute_t<E>* sb, int64_t am, int64_t em) {
  using T = sv::compute_t<E>;
  using V = sv::Vec<T>;
  using R = typename V::R;
  using Io = sv::Io<E>;
  constexpr int N = V::N;
  constexpr int NV = static_cast<int>(fwd_line_vectors<E>());
  R acc[TT][NV];
#pragma GCC unroll 8
  for (int i = 0; i < TT; ++i)
#pragma GCC unroll 4
    for (int h = 0; h < NV; ++h) acc[i][h] = V::zero();
  for (int64_t c = 0; c < cg; ++c) {
    __builtin_prefetch(ls + 4 * lp);
    __builtin_prefetch(rs + 4 * rp - (TT - 1));
    __builtin_prefetch(rs + 4 * rp + NV * N - 1);
    R l[NV];
#pragma GCC unroll 4
    for (int h = 0; h < NV; ++h) l[h] = V::load(ls + h * N);
#pragma GCC unroll 8
    for (int i = 0; i < TT; ++i)
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) acc[i][h] = V::fmadd(l[h], V::loadu(rs + h * N - i), acc[i][h]);
    ls += lp;
    rs += rp;
  }
  if (out != nullptr) {
#pragma GCC unroll 8
    for (int i = 0; i < TT; ++i) {
      if (i >= nk) break;
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) {
        R v = V::mul(acc[i][h], scale);
        if (MASK) {  // lanes [a, e) pair on the row (as in emit_group)
          const int a = static_cast<int>(clamp64(am + i - h * N, 0, N));
          const int e = static_cast<int>(clamp64(em + i - h * N, a, N));
          v = a < e ? V::keep(v, a, e) : V::zero();
        }
        if (stream)
          Io::stream(out + i * plane + h * N, v);
        else
          Io::storeu(out + i * plane + h * N, v);
      }
    }
  } else {
#pragma GCC unroll 8
    for (int i = 0; i < TT; ++i)
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) V::store(sb + (i * NV + h) * N, acc[i][h]);
  }
}

template <class E>
using FwdLineTileFn = void (*)(const sv::compute_t<E>*, int64_t, const sv::compute_t<E>*, int64_t, int64_t, E*,
                               int64_t, int, bool, typename sv::Vec<sv::compute_t<E>>::R, sv::compute_t<E>*,
                               int64_t, int64_t);

// Displacements per line tile: Tune::fwd_line_acc accumulators over NV vectors.
template <class E>
constexpr int line_tile_max() {
  return static_cast<int>(max64(1, Tune::fwd_line_acc / fwd_line_vectors<E>()));
}

template <class E, int TT, bool MASK>
FwdLineTileFn<E> line_tile_for() {
  if constexpr (TT <= line_tile_max<E>()) return &fwd_line_tile<E, TT, MASK>;
  return nullptr;
}

template <class E, bool MASK>
FwdLineTileFn<E> pick_line_tile(int64_t tt) {
  switch (tt) {
    case 1: return line_tile_for<E, 1, MASK>();
    case 2: return line_tile_for<E, 2, MASK>();
    case 3: return line_tile_for<E, 3, MASK>();
    case 4: return line_tile_for<E, 4, MASK>();
    case 5: return line_tile_for<E, 5, MASK>();
    case 6: return line_tile_for<E, 6, MASK>();
    default: return line_tile_for<E, 7, MASK>();
  }
}

template <class E>
void forward(const Shape& s, const Pointers<E>& p, int64_t begin, int64_t end) {
  using T = sv::compute_t<E>;
  using V = sv::Vec<T>;
  using Io = sv::Io<E>;
  constexpr int N = V::N;
  const Live live = live_band(s);
  const int64_t cg = s.C / s.G, W = s.W, S = s.stride, D = live.D, DA = s.D, kp = live.k0;
  if (D == 0) {
    for (int64_t item = begin; item < end; ++item)
      zero_rows(p.out, s, s.G * DA, (item / s.H) % s.B, (item / (s.H * s.B)) * DA,
                (item / (s.H * s.B) + 1) * DA, item % s.H);
    return;
  }
  // Diagonals t in [tmin, tmin + nt) cover k = l + t in [0, D) for every lane;
  // direct: tile rows are the displacements k in [0, nt).
  const bool direct = narrow_band(D);
  // x vectors per output line (see the x loops)
  constexpr int64_t NV = line_vectors<E>(), P = NV * N;
  // x vectors per line tile (NVL, PL columns)
  constexpr int64_t NVL = fwd_line_vectors<E>(), PL = NVL * N;
  // Direct bands on paths with line tiles: tiles of TT displacements by one line.
  const bool lines = direct && Tune::fwd_lines;
  const int64_t tmin = direct ? 0 : -(N - 1), nd = direct ? D : D + N - 1;
  const int64_t tt_max = lines ? min64(line_tile_max<E>(), 7) : Tune::fwd_tt;  // (pick_line_tile: 1..7)
  const int64_t ntiles = ceil_div(nd, tt_max);
  const int64_t TT = lines ? ceil_div(nd, ntiles) : max64(2, round_up(ceil_div(nd, ntiles), 2));
  const int64_t nt = ntiles * TT;
  const FwdTileFn<T> tile = lines ? nullptr : pick_fwd_tile<T>(TT, direct);
  const FwdLineTileFn<E> line_tile = lines ? pick_line_tile<E, false>(TT) : nullptr;
  const FwdLineTileFn<E> line_tile_masked = lines ? pick_line_tile<E, true>(TT) : nullptr;
  // Columns staged per class: x vectors, or whole lines for the line tiles.
  const int64_t xn_max = ceil_div(W, S), xp_max = round_up(xn_max, lines ? PL : N);
  // Right copy: j' in [jlo, jhi) = [-(tmin + nt - 1), xp + N - 1).
  const int64_t jlo = -(tmin + nt - 1);
  const int64_t lp = odd_pitch<T>(xp_max, N), rp = odd_pitch<T>(xp_max + N - 1 - jlo, N);
  Carver<T> cv;
  // (+4 rows: the tile prefetches 4 channels ahead)
  const int64_t o_ls = cv.take((cg + 4) * lp), o_rs = cv.take((cg + 4) * rp);
  // two groups of NV x vectors in SB
  const int64_t o_sb = cv.take(2 * NV * nt * N);
  T* const buf = static_cast<T*>(thread_scratch(size_t(cv.total) * sizeof(T)));
  T* const LS = buf + o_ls;
  T* const RS = buf + o_rs;
  T* const SB = buf + o_sb;
  const bool stream_out = stream_forward<E>(s) && (!lines || Tune::stream_fwd_lines);
  const typename V::GI out_idx = V::index(-(N - 1));  // lane l reads SB[(t = k - l)][l]
  const typename V::R scale = V::set1(T(1) / T(cg));
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % s.H, b = (item / s.H) % s.B, g = item / (s.H * s.B);
    zero_rows(p.out, s, s.G * DA, b, g * DA, g * DA + kp, y);
    zero_rows(p.out, s, s.G * DA, b, g * DA + kp + D, (g + 1) * DA, y);
    for (int64_t r = 0; r < S && r < W; ++r) {
      const int64_t Xn = ceil_div(W - r, S), Xp = round_up(Xn, N), Xs = lines ? round_up(Xn, PL) : Xp;
      const int64_t jb = r - live.min_disp;  // right position of class column j' = 0
      for (int64_t c = 0; c < cg; ++c) {
        if (r == 0 && c + Tune::stage_prefetch < cg) {
          prefetch_row(plane_row(p.left, s, s.C, b, g * cg + c + Tune::stage_prefetch, y), W);
          prefetch_row(plane_row(p.right, s, s.C, b, g * cg + c + Tune::stage_prefetch, y), W);
        }
        stage_row(plane_row(p.left, s, s.C, b, g * cg + c, y), r, S, 0, W, Xs, LS + c * lp);
        stage_row(plane_row(p.right, s, s.C, b, g * cg + c, y), jb + S * jlo, S, 0, W,
                  Xs + N - 1 - jlo, RS + c * rp);
      }
      // out[k][x] of an x vector at x0 from its diagonals in sb; 0 where x - d_k is
      // off the row. Written in slices during the next group's tiles (emit_group),
      // so the stores drain while the FMAs run.
      // Lane l pairs x' = x0 + l with right position jb + S (x0 + l - k), on the row
      // for l in [a0 + k - x0, e0 + k - x0) (hoisted: two divisions per vector cost
      // as much as the gather).
      const int64_t a0 = ceil_div_s(-jb, S), e0 = ceil_div_s(W - jb, S);
      const int64_t plane = s.H * s.W;
      const bool planes_aligned = (plane * int64_t(sizeof(E))) % Io::kBytes == 0;
      E* const row0 = plane_row(p.out, s, s.G * DA, b, g * DA + kp, y);
      // The x vectors go in groups of NV, one 64-byte line of each plane (float on
      // avx2: 2 vectors; bf16 / fp16: 4; see tuning.h): a group's tiles run while the
      // previous group is written, plane by plane, its NV vectors back to back.
      // Vector h of the group at xa has its sums in sbp + h nt N.
      auto emit_group = [&](int64_t xa, const T* sbp, int64_t k_begin, int64_t k_end) {
        const int nv = static_cast<int>(min64(NV, (Xp - xa) / N));
        int nx[NV];
        int64_t kf0[NV], kf1[NV];
        bool fast[NV];
        for (int h = 0; h < nv; ++h) {
          const int64_t x0 = xa + h * N;
          nx[h] = static_cast<int>(min64(N, Xn - x0));
          // Planes whose lanes [0, nx) all pair on the row, k in [kf0, kf1): no masks
          // (most of the output); the others keep the lanes in [a, e) only.
          kf0[h] = x0 + nx[h] - e0;
          kf1[h] = x0 - a0 + 1;
          // Whole aligned vectors in aligned planes: streamed directly (store_lanes'
          // per-vector checks measured 2 % of the main-size forward).
          fast[h] = stream_out && S == 1 && nx[h] == N && planes_aligned &&
                    (reinterpret_cast<uintptr_t>(row0 + x0) & (Io::kBytes - 1)) == 0;
        }
        for (int64_t k = k_begin; k < k_end; ++k) {
          E* const prow = row0 + k * plane;
          for (int h = 0; h < nv; ++h) {
            const int64_t x0 = xa + h * N;
            const T* const sb = sbp + h * nt * N;
            auto sums = [&](int a, int e) {
              return direct ? V::load(sb + k * N) : V::gather(sb + (k - tmin) * N, out_idx, a, e);
            };
            if (k >= kf0[h] && k < kf1[h]) {
              const typename V::R v = V::mul(sums(0, N), scale);
              if (fast[h])
                Io::stream(prow + x0, v);
              else
                store_lanes(prow, r + S * x0, S, v, nx[h], stream_out);
            } else {
              const int a = static_cast<int>(clamp64(a0 + k - x0, 0, nx[h]));
              const int e = static_cast<int>(clamp64(e0 + k - x0, a, nx[h]));
              // (Tiles skipped below hold only lanes outside [a, e).)
              const typename V::R v = a < e ? V::keep(V::mul(sums(a, e), scale), a, e) : V::zero();
              store_lanes(prow, r + S * x0, S, v, nx[h], stream_out);
            }
          }
        }
      };
      if (lines) {
        // Line tiles, emitted as they finish: from the registers where every lane
        // of the tile pairs on the row (the whole line, planes k in [kf0, kf1) of
        // both ends), else through SB with the band-end masks as in emit_group.
        // Displacement tiles outer, lines inner: a tile's TT planes are written
        // along the row before the next TT (TT write streams at a time, not D;
        // group-wise fwd 8.2-8.5 -> 7.8-8.2 ms streamed, and see stream_fwd_lines).
        const bool line_aligned = (reinterpret_cast<uintptr_t>(row0) & (Io::kBytes - 1)) == 0;
        for (int64_t it = 0; it < ntiles; ++it) {
          const int64_t k0 = it * TT, nk = min64(TT, D - k0);
          E* const prow = row0 + k0 * plane;
          for (int64_t x0 = 0; x0 < Xp; x0 += PL) {
            const int nv = static_cast<int>(min64(NVL, (Xp - x0) / N));
            const int nx_last = static_cast<int>(min64(N, Xn - (x0 + (NVL - 1) * N)));
            // Lanes [0, N) of vectors 0 and NVL - 1 pair on the row for k in [kf0, kf1).
            const int64_t kf0 = x0 + PL - e0, kf1 = x0 - a0 + 1;
            const bool whole = S == 1 && nv == NVL && nx_last == N &&
                               (!stream_out || (planes_aligned && line_aligned));
            // Skip a tile whose right columns j' = x0 + l - k all lie off the row.
            const int64_t jfirst = jb + S * (x0 - (k0 + nk - 1)), jlast = jb + S * (x0 + PL - 1 - k0);
            const bool none = jlast < 0 || jfirst >= W;
            if (!none && whole) {  // masked at the band ends only where some lane is off the row
              (k0 >= kf0 && k0 + nk <= kf1 ? line_tile : line_tile_masked)(
                  LS + x0, lp, RS + (x0 - k0 - jlo), rp, cg, prow + x0, plane, static_cast<int>(nk), stream_out,
                  scale, nullptr, a0 + k0 - x0, e0 + k0 - x0);
              continue;
            }
            if (!none)
              line_tile(LS + x0, lp, RS + (x0 - k0 - jlo), rp, cg, nullptr, plane, static_cast<int>(nk),
                        stream_out, scale, SB, 0, 0);
            for (int64_t i = 0; i < nk; ++i) {
              const int64_t k = k0 + i;
              for (int h = 0; h < nv; ++h) {
                const int64_t xh = x0 + h * N;
                const int nx = static_cast<int>(min64(N, Xn - xh));
                const int a = static_cast<int>(clamp64(a0 + k - xh, 0, nx));
                const int e = static_cast<int>(clamp64(e0 + k - xh, a, nx));
                const typename V::R v =
                    !none && a < e ? V::keep(V::mul(V::load(SB + (i * NVL + h) * N), scale), a, e) : V::zero();
                store_lanes(prow + i * plane, r + S * xh, S, v, nx, stream_out);
              }
            }
          }
        }
        continue;
      }
      for (int64_t x0 = 0; x0 < Xp; x0 += P) {
        T* const cur = SB + ((x0 / P) % 2) * NV * nt * N;
        const T* const prev = SB + ((x0 / P + 1) % 2) * NV * nt * N;
        const int64_t nv = min64(NV, (Xp - x0) / N), slices = nv * ntiles;
        for (int64_t h = 0; h < nv; ++h) {
          const int64_t xa = x0 + h * N;
          for (int64_t it = 0; it < ntiles; ++it) {
            const int64_t sl = h * ntiles + it;
            if (x0 > 0) emit_group(x0 - P, prev, sl * D / slices, (sl + 1) * D / slices);
            const int64_t t0 = tmin + it * TT;
            // Skip a tile whose right columns j' = xa - t0 - i (+ lane) all lie off the row.
            const int64_t jfirst = jb + S * (xa - t0 - TT + 1);
            const int64_t jlast = jb + S * (xa - t0 + (direct ? N - 1 : 0));
            if (jlast < 0 || jfirst >= W) continue;
            tile(LS + xa, lp, RS + (xa - t0 - jlo), rp, cg, cur + h * nt * N + it * TT * N);
          }
        }
      }
      const int64_t xl = (Xp - 1) / P * P;  // the last group
      emit_group(xl, SB + ((xl / P) % 2) * NV * nt * N, 0, D);
    }
  }
  sv::stream_fence();
}

// ---------------------------------------------------------------------------
// Backward with the channels in the lanes. In class coordinates (x' pairs with
// j' = x' - k, k in [0, D)), with G' the gradient rows (0 where a pair is off the
// row) and RT / LT transposed row copies ([column][channel], 0 off the row):
//     grad_left[x'][c]  = sum_k G'[k][x']      * RT[x' - k][c]
//     grad_right[j'][c] = sum_k G'[k][j' + k]  * LT[j' + k][c]
// A tile holds X columns by CV channel vectors; step k broadcasts one G' value
// per column and reads the copy rows x + DIR k (DIR = -1 left, +1 right), which
// slide by one row per step: X of them stay in registers (slot m mod X) and one
// is loaded per step. All loads aligned, every FMA useful, no band-edge masks:
// an off-row pair multiplies a zeroed G' by a zeroed copy row.
constexpr int pos_mod(int a, int m) { return ((a % m) + m) % m; }

template <class T, int X, int CV, int DIR>
void lanes_tile(const T* g, int64_t gstep, const T* rows, int64_t cpd, int64_t D, T* out) {
  using V = sv::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N;
  R acc[X][CV], w[X][CV];
#pragma GCC unroll 16
  for (int x = 0; x < X; ++x)
#pragma GCC unroll 4
    for (int v = 0; v < CV; ++v) {
      acc[x][v] = V::zero();
      w[x][v] = V::load(rows + x * cpd + v * N);  // k = 0: column x reads row x
    }
  for (int64_t k0 = 0; k0 < D; k0 += X) {
#pragma GCC unroll 16
    for (int kk = 0; kk < X; ++kk) {
      const int64_t k = k0 + kk;
      if (k >= D) break;
      if (k > 0) {  // the row entering the window; it takes the slot of the one leaving
        const int64_t m = DIR < 0 ? -k : X - 1 + k;
        const int slot = DIR < 0 ? pos_mod(-kk, X) : pos_mod(X - 1 + kk, X);
#pragma GCC unroll 4
        for (int v = 0; v < CV; ++v) w[slot][v] = V::load(rows + m * cpd + v * N);
      }
      const T* gk = g + k * gstep;
#pragma GCC unroll 16
      for (int x = 0; x < X; ++x) {
        const R gb = V::bcast(gk + x);
        const int slot = pos_mod(x + DIR * kk, X);
#pragma GCC unroll 4
        for (int v = 0; v < CV; ++v) acc[x][v] = V::fmadd(gb, w[slot][v], acc[x][v]);
      }
    }
  }
#pragma GCC unroll 16
  for (int x = 0; x < X; ++x)
#pragma GCC unroll 4
    for (int v = 0; v < CV; ++v) V::store(out + x * cpd + v * N, acc[x][v]);
}

template <class T>
using LanesTileFn = void (*)(const T*, int64_t, const T*, int64_t, int64_t, T*);

// The same sums stepped along the copy rows instead of the displacements (paths with
// Tune::bwd_by_row_x1 / _x2): step m loads one copy row (CV vectors, used by all X columns)
// and broadcasts, for column i, the G' value that pairs it, at g + m sm + i si:
//     left:  row j' = x0 - (D - 1) + m, column x' = x0 + i, k = i + D - 1 - m
//     right: row x' = j0 + m,           column j' = j0 + i, k = m - i
// D + X - 1 steps; column i takes part in steps m with k in [0, D), i.e.
// m - D + 1 <= i <= m, so the first and last X - 1 steps skip the columns outside
// (never 0 times a copy value: an infinite input must not make a NaN where the
// reference has no term). X CV accumulators, each FMA independent of the other
// X CV - 1 of its step: enough chains to cover the FMA latency (Zen 3: 4 cycles, 2
// per cycle) where the window tile's 3 x 2 are latency-bound. Per step: CV aligned
// loads (vmovaps) and X broadcasts (vbroadcastss) for X CV FMAs (vfmadd231ps); no
// window registers, so X can be twice as large.
template <class T, int X, int CV>
void rows_tile(const T* g, int64_t sm, int64_t si, const T* rows, int64_t cpd, int64_t D, T* out) {
  using V = sv::Vec<T>;
  using R = typename V::R;
  constexpr int N = V::N;
  R acc[X][CV];
#pragma GCC unroll 16
  for (int x = 0; x < X; ++x)
#pragma GCC unroll 4
    for (int v = 0; v < CV; ++v) acc[x][v] = V::zero();
  auto step = [&](int64_t m, auto all) {
    R w[CV];
#pragma GCC unroll 4
    for (int v = 0; v < CV; ++v) w[v] = V::load(rows + m * cpd + v * N);
    const T* gm = g + m * sm;
#pragma GCC unroll 16
    for (int x = 0; x < X; ++x) {
      if (!decltype(all)::value && (x > m || x + D <= m)) continue;
      const R gb = V::bcast(gm + x * si);
#pragma GCC unroll 4
      for (int v = 0; v < CV; ++v) acc[x][v] = V::fmadd(gb, w[v], acc[x][v]);
    }
  };
  const int64_t steps = D + X - 1, ramp = min64(X - 1, steps);
  for (int64_t m = 0; m < ramp; ++m) step(m, std::false_type{});
  for (int64_t m = X - 1; m < D; ++m) step(m, std::true_type{});
  for (int64_t m = max64(D, X - 1); m < steps; ++m) step(m, std::false_type{});
#pragma GCC unroll 16
  for (int x = 0; x < X; ++x)
#pragma GCC unroll 4
    for (int v = 0; v < CV; ++v) V::store(out + x * cpd + v * N, acc[x][v]);
}

// A transposed result ot[q][c] (q < nq, c < cg) waiting to be written, times
// scale, to the channel rows first_row + c * plane at positions pos0 + S q. It is
// written in slices between the tiles of the next phase: a burst of streamed
// stores stalls on the write bandwidth, spread out they drain while the FMAs run
// (measured: the residual-size backward 11 % faster, the main size unchanged).
// A block is NV N columns by N channels (NV transposes), so that each channel row
// gets NV adjacent vectors: one whole 64-byte line (float on avx2: 2 vectors), which
// a streaming store writes without a partial write-combining flush (Zen 3, see
// tuning.h) and a plain store fills before the next row's line is touched.
template <class T, class E>
struct PendingStore {
  static constexpr int N = sv::Vec<T>::N;
  static constexpr int NV = static_cast<int>(line_vectors<E>());
  static constexpr int BW = NV * N;  // columns per block
  const T* ot = nullptr;  // rows [0, round_up(nq, BW)) readable
  E* first_row = nullptr;
  int64_t cpd = 0, nq = 0, cg = 0, plane = 0, pos0 = 0, S = 1;
  T scale = T(1);
  bool stream = false;
  int64_t q = 0, c0 = 0;  // next block

  int64_t blocks() const { return ot == nullptr ? 0 : ceil_div(nq, BW) * ceil_div(cg, N); }
  // Writes up to n blocks.
  void step(int64_t n) {
    using V = sv::Vec<T>;
    using R = typename V::R;
    if (ot == nullptr) return;
    const R sc = V::set1(scale);
    for (; n > 0 && q < nq; --n) {
      R a[NV][N];
      int cnt[NV];
      for (int h = 0; h < NV; ++h) {
        for (int e = 0; e < N; ++e) a[h][e] = V::load(ot + (q + h * N + e) * cpd + c0);
        V::transpose(a[h]);
        cnt[h] = static_cast<int>(clamp64(nq - q - h * N, 0, N));
      }
      for (int64_t c = 0; c < N && c0 + c < cg; ++c) {
        E* const row = first_row + (c0 + c) * plane;
        for (int h = 0; h < NV && cnt[h] > 0; ++h)
          store_lanes(row, pos0 + S * (q + h * N), S, V::mul(a[h][c], sc), cnt[h], stream);
      }
      c0 += N;
      if (c0 >= cg) c0 = 0, q += BW;
    }
    if (q >= nq) ot = nullptr;
  }
  void finish() { step(int64_t(1) << 62); }
};

template <class E>
void backward_lanes(const Shape& s, const Pointers<E>& p, int64_t begin, int64_t end,
                    const Live& live) {
  using T = sv::compute_t<E>;
  using V = sv::Vec<T>;
  constexpr int N = V::N;
  const int64_t cg = s.C / s.G, W = s.W, S = s.stride, D = live.D, DA = s.D, kp = live.k0;
  // One channel vector per tile (and wider tiles) when the group fits in one.
  const bool one = cg <= N;
  const bool by_row = one ? Tune::bwd_by_row_x1 : Tune::bwd_by_row_x2;
  constexpr int L1 = Tune::lanes_x1, L2 = Tune::lanes_x2, R1 = Tune::rows_x1, R2 = Tune::rows_x2;
  const int64_t X = one ? (by_row ? R1 : L1) : (by_row ? R2 : L2), CB = one ? N : 2 * N;
  const LanesTileFn<T> tile_left = one ? &lanes_tile<T, L1, 1, -1> : &lanes_tile<T, L2, 2, -1>;
  const LanesTileFn<T> tile_right = one ? &lanes_tile<T, L1, 1, 1> : &lanes_tile<T, L2, 2, 1>;
  using RowsTileFn = void (*)(const T*, int64_t, int64_t, const T*, int64_t, int64_t, T*);
  const RowsTileFn rows_fn = one ? &rows_tile<T, R1, 1> : &rows_tile<T, R2, 2>;
  const int64_t cpd = round_up(cg, CB);
  const int64_t xn_max = ceil_div(W, S);
  const int64_t xt_max = round_up(xn_max, X) + X;  // tiled columns of either gradient (+ slack)
  const int64_t shift = ceil_div(live.min_disp < 0 ? -live.min_disp : live.min_disp, S) + 1;
  // G' columns x' in [wlo, whi) with wlo >= -shift and whi <= xt_max + shift + D.
  const int64_t span_max = xt_max + 2 * shift + D + N;
  const int64_t gpitch = odd_pitch<T>(span_max, N);
  const int64_t ot_rows = round_up(xt_max, PendingStore<T, E>::BW);  // whole blocks are read
  Carver<T> cv;
  const int64_t o_g = cv.take(D * gpitch), o_t = cv.take((xt_max + D + N) * cpd);
  const int64_t o_o = cv.take(ot_rows * cpd), o_o2 = cv.take(ot_rows * cpd);
  T* const buf = static_cast<T*>(thread_scratch(size_t(cv.total) * sizeof(T)));
  T* const GR = buf + o_g;  // G'[k][x' - wlo]
  T* const CT = buf + o_t;  // RT[j' + D - 1] or LT[x' - jl] (one at a time)
  T* const OT[2] = {buf + o_o, buf + o_o2};  // result rows [column][channel], by phase parity
  const E* crow[N];
  const bool stream_out = stream_backward<E>(s);
  PendingStore<T, E> pending;
  int cur = 0;
  // A phase: tiles (x0 over [0, nt) by X, per channel block) writing OT[cur] while
  // the previous phase's result is written out; then this result becomes pending.
  // The next item's gradient rows, prefetched a few lines per tile (where they are
  // at most Tune::bwd_prefetch_next_bytes): short rows (group-wise: 48 rows of 512
  // bytes, each in another plane) defeat the hardware prefetchers, and their copy
  // otherwise waits out the memory latency row by row.
  const int64_t row_lines = ceil_div(W * int64_t(sizeof(E)), 64) + 1;
  const bool prefetch_next = D * row_lines * 64 <= Tune::bwd_prefetch_next_bytes;
  const int64_t next_tiles = max64(1, 2 * S * ceil_div(cg, CB) * ceil_div(xt_max, X));
  const int64_t next_per_tile = ceil_div(D * row_lines, next_tiles);
  int64_t next_item = -1, next_k = 0;
  auto prefetch_next_rows = [&] {
    for (int64_t n = 0; n < next_per_tile && next_item >= 0; ++next_k) {
      if (next_k == D) {
        next_item = -1;
        break;
      }
      const int64_t y = next_item % s.H, b = (next_item / s.H) % s.B, g = next_item / (s.H * s.B);
      prefetch_row(plane_row(p.grad_out, s, s.G * DA, b, g * DA + kp + next_k, y), W);
      n += row_lines;
    }
  };
  auto phase = [&](auto tile_at, int64_t nt, E* first_row, int64_t nq, int64_t pos0) {
    const int64_t tiles = ceil_div(cg, CB) * ceil_div(nt, X);
    const int64_t per_tile = ceil_div(pending.blocks(), max64(tiles, 1));
    for (int64_t c0 = 0; c0 < cg; c0 += CB)
      for (int64_t x0 = 0; x0 < nt; x0 += X) {
        tile_at(x0, c0, OT[cur] + x0 * cpd + c0);
        pending.step(per_tile);
        prefetch_next_rows();
      }
    pending.finish();
    pending = PendingStore<T, E>{OT[cur], first_row, cpd, nq, cg, s.H * s.W, pos0, S, T(1) / T(cg), stream_out};
    cur ^= 1;
  };
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % s.H, b = (item / s.H) % s.B, g = item / (s.H * s.B);
    next_item = prefetch_next && item + 1 < end ? item + 1 : -1;
    next_k = 0;
    for (int64_t r = 0; r < S; ++r) {  // every class: grad_right classes are (r - min) mod S
      const int64_t Xn = r < W ? ceil_div(W - r, S) : 0, Xt = round_up(Xn, X);
      const int64_t jb = r - live.min_disp;  // position of class column j' = 0
      const int64_t jl = ceil_div_s(-jb, S), jh = ceil_div_s(W - jb, S);
      const int64_t Jt = round_up(max64(jh - jl, 0), X);
      const int64_t wlo = min64(0, jl), whi = max64(Xt, jl + Jt + D);
      for (int64_t k = 0; k < D; ++k) {
        const int64_t d = live.min_disp + k * S;
        stage_row(plane_row(p.grad_out, s, s.G * DA, b, g * DA + kp + k, y), r + S * wlo, S,
                  max64(0, d), min64(W, W + d), whi - wlo, GR + k * gpitch);
      }
      // Transposed copy of rows src at positions pos0 + S q, q in [0, nq).
      auto stage_t = [&](const E* src, int64_t pos0, int64_t nq) {
        for (int64_t c0 = 0; c0 < cg; c0 += N) {
          const int64_t nr = min64(N, cg - c0);
          for (int64_t l = 0; l < nr; ++l) crow[l] = plane_row(src, s, s.C, b, g * cg + c0 + l, y);
          pack(crow, nr, pos0, S, 0, W, nq, CT + c0, cpd);
        }
      };
      if (p.grad_left && Xn > 0) {
        stage_t(p.right, jb - S * (D - 1), Xt + D - 1);  // j' in [-(D - 1), Xt)
        phase([&](int64_t x0, int64_t c0, T* out) {
                if (by_row)
                  rows_fn(GR + (x0 - wlo) + (D - 1) * gpitch, -gpitch, gpitch + 1, CT + x0 * cpd + c0, cpd, D,
                          out);
                else
                  tile_left(GR + (x0 - wlo), gpitch, CT + (x0 + D - 1) * cpd + c0, cpd, D, out);
              },
              Xt, plane_row(p.grad_left, s, s.C, b, g * cg, y), Xn, r);
      }
      if (p.grad_right && jh > jl) {
        stage_t(p.left, r + S * jl, Jt + D - 1);  // x' in [jl, jl + Jt + D - 1)
        phase([&](int64_t j0, int64_t c0, T* out) {
                if (by_row)
                  rows_fn(GR + (jl + j0 - wlo), gpitch + 1, -gpitch, CT + j0 * cpd + c0, cpd, D, out);
                else
                  tile_right(GR + (jl + j0 - wlo), gpitch + 1, CT + j0 * cpd + c0, cpd, D, out);
              },
              Jt, plane_row(p.grad_right, s, s.C, b, g * cg, y), jh - jl, jb + S * jl);
      }
    }
  }
  pending.finish();
  sv::stream_fence();
}

// ---------------------------------------------------------------------------
// Backward with x in the lanes (Tune::bwd_lines_max_d), the same sums as backward_lanes
// from plain (untransposed) row copies, each gradient row written from the
// registers in whole lines:
//     grad_left[c][x']  = sum_k G'[k][x']     * RS[c][x' - k]
//     grad_right[c][j'] = sum_k G'[k][j' + k] * LS[c][j' + k]
// A tile is CB channels by one output line (NV vectors); step k loads NV G' vectors
// and CB NV copy vectors (unaligned, DIR = -1 left, +1 right: vfmadd231ps with a
// memory operand on avx2) for CB NV FMAs, D steps, k ascending. Against
// backward_lanes: no transposing copies (pack) nor transposing stores, no ramp
// steps, at one load per FMA. Off-row pairs multiply a zeroed G' by a zeroed copy
// value as there.
template <class E, int CB, int DIR>
void bwd_line_tile(const sv::compute_t<E>* g, int64_t gstep, const sv::compute_t<E>* rows, int64_t cp, int64_t D,
                   E* out, int64_t plane, bool stream, typename sv::Vec<sv::compute_t<E>>::R scale,
                   sv::compute_t<E>* sb) {
  using T = sv::compute_t<E>;
  using V = sv::Vec<T>;
  using R = typename V::R;
  using Io = sv::Io<E>;
  constexpr int N = V::N;
  constexpr int NV = static_cast<int>(line_vectors<E>());
  R acc[CB][NV];
#pragma GCC unroll 8
  for (int c = 0; c < CB; ++c)
#pragma GCC unroll 4
    for (int h = 0; h < NV; ++h) acc[c][h] = V::zero();
  // The line the next tile (next line, same channels) starts on, for every row.
#pragma GCC unroll 8
  for (int c = 0; c < CB; ++c) __builtin_prefetch(rows + c * cp + (DIR < 0 ? 2 * NV * N - 1 : D + 2 * NV * N));
  for (int64_t k = 0; k < D; ++k) {
    const T* gk = g + k * gstep;
    R gv[NV];
#pragma GCC unroll 4
    for (int h = 0; h < NV; ++h) gv[h] = V::loadu(gk + h * N);
    const T* rk = rows + DIR * k;
#pragma GCC unroll 8
    for (int c = 0; c < CB; ++c)
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) acc[c][h] = V::fmadd(gv[h], V::loadu(rk + c * cp + h * N), acc[c][h]);
  }
  if (out != nullptr) {
#pragma GCC unroll 8
    for (int c = 0; c < CB; ++c)
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) {
        const R v = V::mul(acc[c][h], scale);
        if (stream)
          Io::stream(out + c * plane + h * N, v);
        else
          Io::storeu(out + c * plane + h * N, v);
      }
  } else {
#pragma GCC unroll 8
    for (int c = 0; c < CB; ++c)
#pragma GCC unroll 4
      for (int h = 0; h < NV; ++h) V::store(sb + (c * NV + h) * N, acc[c][h]);
  }
}

template <class E>
using BwdLineTileFn = void (*)(const sv::compute_t<E>*, int64_t, const sv::compute_t<E>*, int64_t, int64_t, E*,
                               int64_t, bool, typename sv::Vec<sv::compute_t<E>>::R, sv::compute_t<E>*);

// Channels per backward line tile: Tune::bwd_line_acc accumulators over NV vectors (at most 7).
template <class E>
constexpr int64_t bwd_line_channels() {
  return min64(7, max64(1, Tune::bwd_line_acc / line_vectors<E>()));
}

template <class E, int CB, int DIR>
BwdLineTileFn<E> bwd_line_tile_for() {
  if constexpr (CB <= bwd_line_channels<E>()) return &bwd_line_tile<E, CB, DIR>;
  return nullptr;
}

template <class E, int DIR>
BwdLineTileFn<E> pick_bwd_line_tile(int64_t cb) {
  switch (cb) {
    case 1: return bwd_line_tile_for<E, 1, DIR>();
    case 2: return bwd_line_tile_for<E, 2, DIR>();
    case 3: return bwd_line_tile_for<E, 3, DIR>();
    case 4: return bwd_line_tile_for<E, 4, DIR>();
    case 5: return bwd_line_tile_for<E, 5, DIR>();
    case 6: return bwd_line_tile_for<E, 6, DIR>();
    default: return bwd_line_tile_for<E, 7, DIR>();
  }
}

template <class E>
void backward_lines(const Shape& s, const Pointers<E>& p, int64_t begin, int64_t end, const Live& live) {
  using T = sv::compute_t<E>;
  using V = sv::Vec<T>;
  using Io = sv::Io<E>;
  constexpr int N = V::N;
  constexpr int64_t NV = line_vectors<E>(), P = NV * N;
  const int64_t cg = s.C / s.G, W = s.W, S = s.stride, D = live.D, DA = s.D, kp = live.k0;
  // Channel blocks [cb0[i], cb0[i + 1]) of balanced sizes up to bwd_line_channels.
  const int64_t nblocks = ceil_div(cg, bwd_line_channels<E>());
  const int64_t xn_max = ceil_div(W, S), xs_max = round_up(xn_max, P);
  const int64_t shift = ceil_div(live.min_disp < 0 ? -live.min_disp : live.min_disp, S) + 1;
  // G' columns x' in [wlo, whi) with wlo >= -shift and whi <= xs_max + shift + D + P.
  const int64_t gpitch = odd_pitch<T>(xs_max + 2 * shift + D + 2 * P, N);
  const int64_t cpitch = odd_pitch<T>(xs_max + D + P, N);
  Carver<T> cv;
  const int64_t o_g = cv.take(D * gpitch), o_c = cv.take(cg * cpitch), o_sb = cv.take(8 * P);
  T* const buf = static_cast<T*>(thread_scratch(size_t(cv.total) * sizeof(T)));
  T* const GR = buf + o_g;  // G'[k][x' - wlo]
  T* const CT = buf + o_c;  // RS[c][j' + D - 1] or LS[c][x' - jl] (one at a time)
  T* const SB = buf + o_sb;
  const bool stream_out = stream_backward<E>(s) && Tune::stream_bwd_lines;
  const int64_t plane = s.H * s.W;
  const bool planes_aligned = (plane * int64_t(sizeof(E))) % Io::kBytes == 0;
  const typename V::R scale = V::set1(T(1) / T(cg));
  // Writes one gradient's class row: lines q0 = 0, P, .. of nq columns at positions
  // pos0 + S q of channel rows first_row + c plane, tile_at(q0, c0, nc, out, sb) per
  // channel block and line (blocks outer: nc rows written at a time, not cg).
  auto gradient = [&](auto tile_at, E* first_row, int64_t nq, int64_t pos0) {
    const bool aligned = (reinterpret_cast<uintptr_t>(first_row + pos0) & (Io::kBytes - 1)) == 0;
    for (int64_t bl = 0; bl < nblocks; ++bl) {
      const int64_t c0 = bl * cg / nblocks, nc = (bl + 1) * cg / nblocks - c0;
      E* const out = first_row + c0 * plane;
      for (int64_t q0 = 0; q0 < nq; q0 += P) {
        const bool whole = S == 1 && nq - q0 >= P && (!stream_out || (planes_aligned && aligned));
        if (whole) {
          tile_at(q0, c0, nc, out + pos0 + q0, nullptr);
          continue;
        }
        tile_at(q0, c0, nc, nullptr, SB);
        for (int64_t c = 0; c < nc; ++c)
          for (int64_t h = 0; h < NV; ++h) {
            const int64_t q = q0 + h * N;
            if (q >= nq) break;
            store_lanes(out + c * plane, pos0 + S * q, S, V::mul(V::load(SB + (c * NV + h) * N), scale),
                        static_cast<int>(min64(N, nq - q)), stream_out);
          }
      }
    }
  };
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % s.H, b = (item / s.H) % s.B, g = item / (s.H * s.B);
    for (int64_t r = 0; r < S; ++r) {  // every class: grad_right classes are (r - min) mod S
      const int64_t Xn = r < W ? ceil_div(W - r, S) : 0, Xs = round_up(Xn, P);
      const int64_t jb = r - live.min_disp;  // position of class column j' = 0
      const int64_t jl = ceil_div_s(-jb, S), jh = ceil_div_s(W - jb, S);
      const int64_t Js = round_up(max64(jh - jl, 0), P);
      const int64_t wlo = min64(0, jl), whi = max64(Xs, jl + Js + D + P);
      // (The rows prefetched a few ahead, as in the forward's copies.)
      constexpr int64_t ahead = Tune::stage_prefetch;
      for (int64_t k = 0; k < D; ++k) {
        const int64_t d = live.min_disp + k * S;
        if (r == 0 && k + ahead < D) prefetch_row(plane_row(p.grad_out, s, s.G * DA, b, g * DA + kp + k + ahead, y), W);
        if (r == 0 && k + ahead >= D && k + ahead - D < cg && p.grad_left)
          prefetch_row(plane_row(p.right, s, s.C, b, g * cg + k + ahead - D, y), W);
        stage_row(plane_row(p.grad_out, s, s.G * DA, b, g * DA + kp + k, y), r + S * wlo, S,
                  max64(0, d), min64(W, W + d), whi - wlo, GR + k * gpitch);
      }
      auto prefetch_copy = [&](const E* src, int64_t c) {
        if (r == 0 && c + ahead < cg) prefetch_row(plane_row(src, s, s.C, b, g * cg + c + ahead, y), W);
      };
      if (p.grad_left && Xn > 0) {
        for (int64_t c = 0; c < cg; ++c) {  // j' in [-(D - 1), Xs)
          prefetch_copy(p.right, c);
          stage_row(plane_row(p.right, s, s.C, b, g * cg + c, y), jb - S * (D - 1), S, 0, W, Xs + D - 1,
                    CT + c * cpitch);
        }
        gradient([&](int64_t x0, int64_t c0, int64_t nc, E* out, T* sb) {
                   pick_bwd_line_tile<E, -1>(nc)(GR + (x0 - wlo), gpitch, CT + c0 * cpitch + x0 + D - 1, cpitch, D,
                                                 out, plane, stream_out, scale, sb);
                 },
                 plane_row(p.grad_left, s, s.C, b, g * cg, y), Xn, r);
      }
      if (p.grad_right && jh > jl) {
        for (int64_t c = 0; c < cg; ++c) {  // x' in [jl, jl + Js + D - 1)
          prefetch_copy(p.left, c);
          stage_row(plane_row(p.left, s, s.C, b, g * cg + c, y), r + S * jl, S, 0, W, Js + D - 1,
                    CT + c * cpitch);
        }
        gradient([&](int64_t j0, int64_t c0, int64_t nc, E* out, T* sb) {
                   pick_bwd_line_tile<E, 1>(nc)(GR + (jl + j0 - wlo), gpitch + 1, CT + c0 * cpitch + j0, cpitch, D,
                                                out, plane, stream_out, scale, sb);
                 },
                 plane_row(p.grad_right, s, s.C, b, g * cg, y), jh - jl, jb + S * jl);
      }
    }
  }
  sv::stream_fence();
}

template <class E>
void backward(const Shape& s, const Pointers<E>& p, int64_t begin, int64_t end) {
  const Live live = live_band(s);
  if (live.D == 0) {  // no pair on the row: zero gradients
    for (int64_t item = begin; item < end; ++item) {
      const int64_t y = item % s.H, b = (item / s.H) % s.B, g = item / (s.H * s.B), cg = s.C / s.G;
      if (p.grad_left) zero_rows(p.grad_left, s, s.C, b, g * cg, (g + 1) * cg, y);
      if (p.grad_right) zero_rows(p.grad_right, s, s.C, b, g * cg, (g + 1) * cg, y);
    }
    return;
  }
  // Groups of one channel vector or less keep backward_lanes (its channels fill the
  // lanes; x-in-the-lanes tiles of so few channels have too few accumulators), and so
  // do wide bands (at one load per FMA backward_lines is the slower one there).
  const bool one = s.C / s.G <= sv::Vec<sv::compute_t<E>>::N;
  if (!one && live.D <= Tune::bwd_lines_max_d)
    backward_lines(s, p, begin, end, live);
  else
    backward_lanes(s, p, begin, end, live);
}

const Kernels table = {
    row_items,      row_items,      forward<float>,  forward<double>, forward<bf16>,
    forward<fp16>,  backward<float>, backward<double>, backward<bf16>, backward<fp16>,
};

}  // namespace
}  // namespace ES_ISA_NS

ES_DEFINE_KERNEL_TABLE(ES_ISA_NS::table)

}  // namespace correlation1d
}  // namespace edgestereo
