// The correlation algorithm, included once per ISA by kernel_<isa>.cpp inside an
// ISA-specific namespace (ES_ISA_NS), after that file's `#pragma GCC target`.
#ifndef ES_ISA_NS
#error "include through kernel_<isa>.cpp"
#endif

#include <cstdint>

#include "correlation1d/kernel.h"

namespace edgestereo {
namespace correlation1d {
namespace ES_ISA_NS {
namespace {

// One item per (batch, group, row): rows are independent in both passes.
int64_t row_items(const Shape& s, int64_t) { return s.B * s.G * s.H; }

template <class T>
void forward(const Shape& s, const Pointers<T>& p, int64_t begin, int64_t end) {
  const int64_t cg = s.C / s.G, H = s.H, W = s.W, HW = H * W;
  const T scale = T(1) / T(cg);
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, bg = item / H, g = bg % s.G, b = bg / s.G;
    const T* L = p.left + ((b * s.C + g * cg) * H + y) * W;
    const T* R = p.right + ((b * s.C + g * cg) * H + y) * W;
    T* out = p.out + ((b * s.G + g) * s.D * H + y) * W;
    for (int64_t i = 0; i < s.D; ++i) {
      const int64_t d = s.min_disp + i * s.stride;
      T* o = out + i * HW;
      for (int64_t x = 0; x < W; ++x) o[x] = T(0);
      const int64_t lo = d > 0 ? d : 0, hi = d < 0 ? W + d : W;
      for (int64_t c = 0; c < cg; ++c) {
        const T* lc = L + c * HW;
        const T* rc = R + c * HW - d;
        for (int64_t x = lo; x < hi; ++x) o[x] += lc[x] * rc[x];
      }
      for (int64_t x = lo; x < hi; ++x) o[x] *= scale;
    }
  }
}

template <class T>
void backward(const Shape& s, const Pointers<T>& p, int64_t begin, int64_t end) {
  const int64_t cg = s.C / s.G, H = s.H, W = s.W, HW = H * W;
  const T scale = T(1) / T(cg);
  for (int64_t item = begin; item < end; ++item) {
    const int64_t y = item % H, bg = item / H, g = bg % s.G, b = bg / s.G;
    const int64_t in_off = ((b * s.C + g * cg) * H + y) * W;
    const T* L = p.left + in_off;
    const T* R = p.right + in_off;
    const T* go = p.grad_out + ((b * s.G + g) * s.D * H + y) * W;
    for (int64_t c = 0; c < cg; ++c) {
      T* gl = p.grad_left ? p.grad_left + in_off + c * HW : nullptr;
      T* gr = p.grad_right ? p.grad_right + in_off + c * HW : nullptr;
      for (int64_t x = 0; x < W; ++x) {
        if (gl) gl[x] = T(0);
        if (gr) gr[x] = T(0);
      }
      for (int64_t i = 0; i < s.D; ++i) {
        const int64_t d = s.min_disp + i * s.stride;
        const int64_t lo = d > 0 ? d : 0, hi = d < 0 ? W + d : W;
        const T* g_i = go + i * HW;
        // d out[x] / d left[x] = right[x - d];  d out[x] / d right[x - d] = left[x].
        if (gl) {
          const T* rc = R + c * HW - d;
          for (int64_t x = lo; x < hi; ++x) gl[x] += g_i[x] * rc[x];
        }
        if (gr) {
          const T* lc = L + c * HW + d;
          const T* gd = g_i + d;
          for (int64_t j = lo - d; j < hi - d; ++j) gr[j] += gd[j] * lc[j];
        }
      }
      for (int64_t x = 0; x < W; ++x) {
        if (gl) gl[x] *= scale;
        if (gr) gr[x] *= scale;
      }
    }
  }
}

}  // namespace

extern const Kernels kernels = {
    row_items, row_items, forward<float>, forward<double>, backward<float>, backward<double>,
};

}  // namespace ES_ISA_NS
}  // namespace correlation1d
}  // namespace edgestereo
