// The edge-aware smoothness algorithm on the SIMD layer (csrc/simd/simd.h), compiled
// once per path by csrc/simd/kernels_<isa>.cpp inside that path's namespace
// (ES_ISA_NS). S is the path's sv::Vec<T>; E the tensors' storage type (float, double,
// bf16, fp16), read and written through sv::Io<E>: the 16-bit types are converted
// exactly on load, computed in float (T), and each stored element rounded once.
//
// Terms, for pixel p = (y, x) and its right (x-term) or lower (y-term) neighbour q:
//   t = |d_q - d_p| * exp(-beta * |E_q - E_p|)
// A term exists when q is inside the image (and p, q are valid with a mask); the
// per-pixel loss is p's x-term plus its y-term. Gradient of a term with weight g:
//   dt/dd_q = -dt/dd_p = (g * w) * sgn(d_q - d_p)                 (w = exp(...))
//   dt/dE_q = -dt/dE_p = (((g * |d_q - d_p|) * w) * -beta) * sgn(E_q - E_p)
// (the multiplication order of torch's autograd on the reference).
#ifndef ES_ISA_NS
#error "include through csrc/simd/ops.h"
#endif

#include "smoothness/kernel.h"

namespace edgestereo {
namespace smoothness {
namespace ES_ISA_NS {
namespace {

namespace sv = ::edgestereo::simd::ES_ISA_NS;
#include "smoothness/tuning.h"
using Tune = Tuning<sv::kIsa>;

// All lanes (Full) or the first n of them, from / to storage E (T or a 16-bit type).
template <class S, bool Full, class E>
inline typename S::R ld(const E* p, int64_t n) {
  using Io = sv::Io<E>;
  static_assert(std::is_same<typename Io::V, S>::value, "E is computed in S's type");
  if constexpr (Full) {
    return Io::loadu(p);
  } else {
    return Io::load_n(p, n);
  }
}
template <class S, bool Full, class E>
inline void st(E* p, typename S::R v, int64_t n) {
  using Io = sv::Io<E>;
  if constexpr (Full) {
    Io::storeu(p, v);
  } else {
    Io::store_n(p, v, n);
  }
}

// |d_q - d_p| * exp(-beta * |E_q - E_p|), as the reference computes it.
template <class S>
inline typename S::R term(typename S::R dp, typename S::R dq, typename S::R ep,
                          typename S::R eq, typename S::R neg_beta) {
  return S::mul(S::abs(S::sub(dq, dp)), sv::exp<S>(S::mul(S::abs(S::sub(eq, ep)), neg_beta)));
}

// ---- forward -------------------------------------------------------------------

template <class E>
struct Row {
  const E* d;
  const E* e;
  const uint8_t* m;  // null without a mask
  int64_t W;
  bool down;         // the row below is in the same image (y-terms exist)
};

// Pixels [x, x + n) of a row; x-terms exist for the first nx of them (Full: n = nx
// = N). Adds the per-pixel losses to `acc` (Reduce) or stores them to `out`.
template <class S, bool Masked, bool Reduce, bool Full, class E>
inline void forward_step(const Row<E>& row, int64_t x, int64_t n, int64_t nx,
                         typename S::R neg_beta, E* out, typename S::Acc& acc, int64_t& count) {
  using V = typename S::R;
  using M = typename S::M;
  const V dp = ld<S, Full>(row.d + x, n), ep = ld<S, Full>(row.e + x, n);
  V t = term<S>(dp, ld<S, Full>(row.d + x + 1, nx), ep, ld<S, Full>(row.e + x + 1, nx),
                neg_beta);
  M vp{};
  if constexpr (Masked) {
    vp = S::valid(row.m + x, n);
    t = S::select(S::both(vp, S::valid(row.m + x + 1, nx)), t);
  } else if constexpr (!Full) {
    t = S::select(S::lanes(nx), t);
  }
  if (row.down) {
    const int64_t W = row.W;
    V ty = term<S>(dp, ld<S, Full>(row.d + x + W, n), ep, ld<S, Full>(row.e + x + W, n),
                   neg_beta);
    if constexpr (Masked) ty = S::select(S::both(vp, S::valid(row.m + x + W, n)), ty);
    t = S::add(t, ty);
  }
  if constexpr (Reduce) {
    // Lanes past n hold exp of zero differences, NaN when beta = inf: drop them.
    if constexpr (!Full) t = S::select(S::lanes(n), t);
    S::acc_add(acc, t);
    if constexpr (Masked) count += S::count(vp);
  } else {
    st<S, Full>(out + x, t, n);
  }
}

template <class S, bool Masked, bool Reduce, class E>
void forward(const Shape& s, const ForwardArgs<E>& a, int64_t begin, int64_t end) {
  constexpr int64_t N = S::N;
  const int64_t H = s.H, W = s.W, rows = s.B * s.H;
  const typename S::R neg_beta = S::set1(a.neg_beta);
  for (int64_t item = begin; item < end; ++item) {
    const int64_t r0 = item * a.rows_per_item;
    const int64_t r1 = r0 + a.rows_per_item < rows ? r0 + a.rows_per_item : rows;
    typename S::Acc acc = S::acc_zero();
    int64_t count = 0;
    for (int64_t r = r0; r < r1; ++r) {
      const Row<E> row{a.d + r * W, a.e + r * W, Masked ? a.valid + r * W : nullptr, W,
                       r % H < H - 1};
      E* out = Reduce ? nullptr : a.out + r * W;
      int64_t x = 0;
      for (; x + N < W; x += N) forward_step<S, Masked, Reduce, true>(row, x, N, N, neg_beta, out, acc, count);
      if (x < W) forward_step<S, Masked, Reduce, false>(row, x, W - x, W - 1 - x, neg_beta, out, acc, count);
    }
    if constexpr (Reduce) {
      a.partial[item] = S::acc_sum(acc);
      if (a.count != nullptr) a.count[item] = count;
    }
  }
}

template <class E, class S>
void forward_entry(const Shape& s, const ForwardArgs<E>& a, int64_t begin, int64_t end) {
  const bool masked = a.valid != nullptr, reduce = a.out == nullptr;
  if (masked && reduce) forward<S, true, true>(s, a, begin, end);
  if (masked && !reduce) forward<S, true, false>(s, a, begin, end);
  if (!masked && reduce) forward<S, false, true>(s, a, begin, end);
  if (!masked && !reduce) forward<S, false, false>(s, a, begin, end);
}

// ---- backward ------------------------------------------------------------------
//
// Each item owns a block of rows and writes only their gradients. A pixel's gradient
// gathers the "fluxes" (dt/dd_q, dt/dE_q) of the four terms it belongs to:
//   grad(y, x) = fx(y, x - 1) - fx(y, x) + fy(y - 1, x) - fy(y, x)
// The fluxes of a row are computed once into small buffers, tile by tile of
// columns; a block recomputes only the y-fluxes of the row above it.

constexpr int64_t kTile = Tune::tile;

template <class T>
struct Flux {
  T* xd;  // indexed by x - (x0 - 1): entry 0 is the column left of the tile
  T* xe;
  T* yd;
  T* ye;
};

// Fluxes of row r at columns [x, x + n); x-terms exist for the first nx of them.
template <class S, bool Masked, bool PerPixel, bool Full, bool XTerms, class E>
inline void flux_step(const Shape& s, const BackwardArgs<E>& a, int64_t r, bool down,
                      int64_t x, int64_t n, int64_t nx, int64_t i, const Flux<typename S::T>& f) {
  using T = typename S::T;
  using V = typename S::R;
  using M = typename S::M;
  const int64_t W = s.W, off = r * W + x;
  const bool need_d = a.grad_d != nullptr, need_e = a.grad_e != nullptr;
  const V nb = S::set1(a.neg_beta);
  const V dp = ld<S, Full>(a.d + off, n), ep = ld<S, Full>(a.e + off, n);
  const V g = PerPixel ? ld<S, Full>(a.grad_out + off, n) : S::set1(a.scale);
  M vp{};
  if constexpr (Masked) vp = S::valid(a.valid + off, n);
  // One term: its two fluxes, zero where it does not exist.
  auto fluxes = [&](V dq, V eq, M ok, bool use_ok, T* out_d, T* out_e, int64_t len) {
    const V dd = S::sub(dq, dp), de = S::sub(eq, ep);
    const V w = sv::exp<S>(S::mul(S::abs(de), nb));
    if (need_d) {
      V gd = S::mul(S::mul(g, w), S::sgn(dd));
      if (use_ok) gd = S::select(ok, gd);
      st<S, Full>(out_d, gd, len);
    }
    if (need_e) {
      V ge = S::mul(S::mul(S::mul(S::mul(g, S::abs(dd)), w), nb), S::sgn(de));
      if (use_ok) ge = S::select(ok, ge);
      st<S, Full>(out_e, ge, len);
    }
  };
  if constexpr (XTerms) {
    const V dq = ld<S, Full>(a.d + off + 1, nx), eq = ld<S, Full>(a.e + off + 1, nx);
    if constexpr (Masked) {
      fluxes(dq, eq, S::both(vp, S::valid(a.valid + off + 1, nx)), true, f.xd + i, f.xe + i, n);
    } else {
      fluxes(dq, eq, S::lanes(nx), !Full, f.xd + i, f.xe + i, n);
    }
  }
  if (down) {
    const V dq = ld<S, Full>(a.d + off + W, n), eq = ld<S, Full>(a.e + off + W, n);
    if constexpr (Masked) {
      fluxes(dq, eq, S::both(vp, S::valid(a.valid + off + W, n)), true, f.yd + i, f.ye + i, n);
    } else {
      fluxes(dq, eq, S::lanes(n), false, f.yd + i, f.ye + i, n);
    }
  } else {
    if (need_d) st<S, Full>(f.yd + i, S::zero(), n);
    if (need_e) st<S, Full>(f.ye + i, S::zero(), n);
  }
}

// Fluxes of row r at columns [xs, x1) into entries [xs - base, x1 - base).
template <class S, bool Masked, bool PerPixel, bool XTerms, class E>
void flux_row(const Shape& s, const BackwardArgs<E>& a, int64_t r, int64_t xs,
              int64_t x1, int64_t base, const Flux<typename S::T>& f) {
  constexpr int64_t N = S::N;
  const int64_t W = s.W;
  const bool down = r % s.H < s.H - 1;  // the row below is in the same image
  for (int64_t x = xs; x < x1; x += N) {
    const int64_t n = x1 - x < N ? x1 - x : N;
    const int64_t nx = W - 1 - x < n ? W - 1 - x : n;
    if (n == N && nx == N) {
      flux_step<S, Masked, PerPixel, true, XTerms>(s, a, r, down, x, N, N, x - base, f);
    } else {
      flux_step<S, Masked, PerPixel, false, XTerms>(s, a, r, down, x, n, nx, x - base, f);
    }
  }
}

// grad = fx[i - 1] - fx[i] + fy_above[i] - fy[i] for columns [x0, x1) of row r.
template <class S, bool Full, class E>
inline void gather_step(E* grad, const typename S::T* fx, const typename S::T* fy_up,
                        const typename S::T* fy, int64_t i, int64_t n) {
  const typename S::R v = S::sub(
      S::add(S::sub(ld<S, Full>(fx + i - 1, n), ld<S, Full>(fx + i, n)), ld<S, Full>(fy_up + i, n)),
      ld<S, Full>(fy + i, n));
  st<S, Full>(grad, v, n);
}

template <class S, class E>
void gather_row(E* grad, const typename S::T* fx, const typename S::T* fy_up,
                const typename S::T* fy, int64_t x0, int64_t x1) {
  constexpr int64_t N = S::N;
  int64_t x = x0;
  for (; x + N <= x1; x += N) gather_step<S, true>(grad + x, fx, fy_up, fy, x - x0 + 1, N);
  if (x < x1) gather_step<S, false>(grad + x, fx, fy_up, fy, x - x0 + 1, x1 - x);
}

template <class S, bool Masked, bool PerPixel, class E>
void backward(const Shape& s, const BackwardArgs<E>& a, int64_t begin, int64_t end) {
  using T = typename S::T;
  const int64_t H = s.H, W = s.W, rows = s.B * s.H;
  alignas(64) T xd[kTile + 1], xe[kTile + 1], yd[2][kTile + 1], ye[2][kTile + 1];
  for (int64_t item = begin; item < end; ++item) {
    const int64_t r0 = item * a.rows_per_item;
    const int64_t r1 = r0 + a.rows_per_item < rows ? r0 + a.rows_per_item : rows;
    for (int64_t x0 = 0; x0 < W; x0 += kTile) {
      const int64_t x1 = x0 + kTile < W ? x0 + kTile : W;
      const int64_t base = x0 - 1, xs = x0 > 0 ? x0 - 1 : 0;
      xd[0] = xe[0] = T(0);  // column -1 (overwritten when x0 > 0)
      int up = 0;
      if (r0 % H != 0) {
        flux_row<S, Masked, PerPixel, false>(s, a, r0 - 1, xs, x1, base,
                                             Flux<T>{xd, xe, yd[up], ye[up]});
      } else {
        for (int64_t i = 0; i <= kTile; ++i) yd[up][i] = ye[up][i] = T(0);
      }
      for (int64_t r = r0; r < r1; ++r) {
        const int cur = 1 - up;
        flux_row<S, Masked, PerPixel, true>(s, a, r, xs, x1, base,
                                            Flux<T>{xd, xe, yd[cur], ye[cur]});
        if (a.grad_d != nullptr) gather_row<S>(a.grad_d + r * W, xd, yd[up], yd[cur], x0, x1);
        if (a.grad_e != nullptr) gather_row<S>(a.grad_e + r * W, xe, ye[up], ye[cur], x0, x1);
        up = cur;
      }
    }
  }
}

template <class E, class S>
void backward_entry(const Shape& s, const BackwardArgs<E>& a, int64_t begin, int64_t end) {
  const bool masked = a.valid != nullptr, per_pixel = a.grad_out != nullptr;
  if (masked && per_pixel) backward<S, true, true>(s, a, begin, end);
  if (masked && !per_pixel) backward<S, true, false>(s, a, begin, end);
  if (!masked && per_pixel) backward<S, false, true>(s, a, begin, end);
  if (!masked && !per_pixel) backward<S, false, false>(s, a, begin, end);
}

const Kernels table = {
    forward_entry<float, sv::Vec<float>>,   forward_entry<double, sv::Vec<double>>,
    forward_entry<bf16, sv::Vec<float>>,    forward_entry<fp16, sv::Vec<float>>,
    backward_entry<float, sv::Vec<float>>,  backward_entry<double, sv::Vec<double>>,
    backward_entry<bf16, sv::Vec<float>>,   backward_entry<fp16, sv::Vec<float>>,
    sv::count_nonzero,
};

}  // namespace
}  // namespace ES_ISA_NS

ES_DEFINE_KERNEL_TABLE(ES_ISA_NS::table)

}  // namespace smoothness
}  // namespace edgestereo
