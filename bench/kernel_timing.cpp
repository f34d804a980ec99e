// Times the kernel tables directly, without torch: the per-path kernels of
// csrc/simd/kernels_<isa>.cpp on the benchmark shapes, float32, outputs reused between
// calls (as the output cache does; warp-bf16: the warp's full-size cases in bfloat16), work items handed out in chunks to T threads from
// a shared counter (as csrc/parallel.h). For A/B measurements of kernel changes: a
// rebuild of one path takes a minute, the extension's build several.
//
//   g++ -std=c++17 -O3 -fno-math-errno -pthread -Icsrc -o /tmp/kernel_timing \
//       bench/kernel_timing.cpp csrc/simd/kernels_portable.cpp csrc/simd/kernels_avx2.cpp
//   /tmp/kernel_timing [threads] [reps] [correlation|warp|warp-bf16|warp-quick|smoothness] [name part]
//
// Built with -DES_WARP_CV_KNOB and run with ES_WARP_CV_AB=1, the warp cases' portable
// column is the avx2 path with its channel-vector rows turned off (the window blocks
// and their scalar runs only) and the avx2 column the default: the two designs timed
// in turns in one process (ES_WARP_CV_AB=2: the avx2 column takes the channel-vector
// rows for every row).
//
// Prints one line per op, case and path: the median ms over the repetitions, the paths
// taking turns within each repetition.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "correlation1d/kernel.h"
#include "disparity_warp/kernel.h"
#include "isa.h"
#include "smoothness/kernel.h"
#include "timing_harness.h"

namespace es = edgestereo;

#ifdef ES_WARP_CV_KNOB
extern "C" int es_warp_cv_policy = 1;
static const int g_warp_cv_ab = std::getenv("ES_WARP_CV_AB") ? std::atoi(std::getenv("ES_WARP_CV_AB")) : 0;
#endif

namespace {

float* randn(int64_t n, unsigned seed) {
  float* p = buffer(n);
  std::mt19937 g(seed);
  std::normal_distribution<float> d;
  for (int64_t i = 0; i < n; ++i) p[i] = d(g);
  return p;
}

struct Case {
  std::string op, name;
  std::function<void(es::Isa)> run;
};

template <es::Isa I>
const es::correlation1d::Kernels& corr() { return es::correlation1d::kernels<I>(); }

void add_correlation(std::vector<Case>& cases, const char* name, int64_t C, int64_t H, int64_t W,
                     int64_t max_disp, int64_t min_disp, int64_t G) {
  using namespace es::correlation1d;
  const int64_t D = max_disp - min_disp + 1;
  Shape s{1, C, H, W, G, min_disp, 1, D};
  float* l = randn(C * H * W, 1);
  float* r = randn(C * H * W, 2);
  float* out = buffer(G * D * H * W);
  float* g = randn(G * D * H * W, 3);
  float* gl = buffer(C * H * W);
  float* gr = buffer(C * H * W);
  auto table = [](es::Isa isa) -> const Kernels& {
    return isa == es::Isa::avx2 ? kernels<es::Isa::avx2>() : kernels<es::Isa::portable>();
  };
  auto chunk = [](int64_t items) { return std::min<int64_t>(8, items / (8 * g_threads)); };
  cases.push_back({"correlation fwd", name, [=](es::Isa isa) {
                     const Kernels& k = table(isa);
                     Pointers<float> p{l, r, out, nullptr, nullptr, nullptr};
                     const int64_t n = k.forward_items(s, 4);
                     parallel(n, chunk(n), [&] { return [&](int64_t b, int64_t e) { k.forward_f32(s, p, b, e); }; });
                   }});
  cases.push_back({"correlation bwd", name, [=](es::Isa isa) {
                     const Kernels& k = table(isa);
                     Pointers<float> p{l, r, nullptr, g, gl, gr};
                     const int64_t n = k.backward_items(s, 4);
                     parallel(n, chunk(n), [&] { return [&](int64_t b, int64_t e) { k.backward_f32(s, p, b, e); }; });
                   }});
}

// bfloat16 copy of p[0, n) (rounded to nearest even).
es::bf16* to_bf16(const float* p, int64_t n) {
  auto* q = static_cast<es::bf16*>(static_cast<void*>(buffer((n + 1) / 2)));
  for (int64_t i = 0; i < n; ++i) q[i] = es::float_to_bf16(p[i]);
  return q;
}

void add_warp(std::vector<Case>& cases, int64_t C, int64_t H, int64_t W, const char* kind,
              bool half = false) {
  using namespace es::disparity_warp;
  Shape s{1, C, H, W, false};
  float* f = randn(C * H * W, 1);
  float* d = buffer(H * W);
  std::mt19937 gen(4);
  std::uniform_real_distribution<float> u(0, 48);
  const std::string k(kind);
  if (k == "constant") {
    for (int64_t i = 0; i < H * W; ++i) d[i] = 20.3f;
  } else if (k == "rough") {
    for (int64_t i = 0; i < H * W; ++i) d[i] = u(gen);
  } else {  // smooth: a coarse random grid (1/32) interpolated bilinearly
    const int64_t ch = std::max<int64_t>(H / 32, 2), cw = std::max<int64_t>(W / 32, 2);
    std::vector<float> c(ch * cw);
    for (auto& v : c) v = u(gen);
    for (int64_t y = 0; y < H; ++y)
      for (int64_t x = 0; x < W; ++x) {
        const float fy = std::clamp((y + 0.5f) * ch / H - 0.5f, 0.0f, float(ch - 1));
        const float fx = std::clamp((x + 0.5f) * cw / W - 0.5f, 0.0f, float(cw - 1));
        const int64_t y0 = std::min<int64_t>(int64_t(fy), ch - 2), x0 = std::min<int64_t>(int64_t(fx), cw - 2);
        const float wy = fy - y0, wx = fx - x0;
        d[y * W + x] = (1 - wy) * ((1 - wx) * c[y0 * cw + x0] + wx * c[y0 * cw + x0 + 1]) +
                       wy * ((1 - wx) * c[(y0 + 1) * cw + x0] + wx * c[(y0 + 1) * cw + x0 + 1]);
      }
  }
  float* out = buffer(C * H * W);
  float* g = randn(C * H * W, 5);
  float* gf = buffer(C * H * W);
  float* gd = buffer(H * W);
  auto table = [](es::Isa isa) -> const Kernels& {
#ifdef ES_WARP_CV_KNOB
    if (g_warp_cv_ab) {
      es_warp_cv_policy = isa == es::Isa::avx2 ? g_warp_cv_ab : 0;
      return kernels<es::Isa::avx2>();
    }
#endif
    return isa == es::Isa::avx2 ? kernels<es::Isa::avx2>() : kernels<es::Isa::portable>();
  };
  const int64_t n = C * H * W;
  es::bf16 *hf = half ? to_bf16(f, n) : nullptr, *hd = half ? to_bf16(d, H * W) : nullptr;
  es::bf16 *hout = half ? to_bf16(out, n) : nullptr, *hg = half ? to_bf16(g, n) : nullptr;
  es::bf16 *hgf = half ? to_bf16(gf, n) : nullptr, *hgd = half ? to_bf16(gd, H * W) : nullptr;
  auto run = [=](es::Isa isa, bool backward) {
    const Kernels& k = table(isa);
    Pointers<float> p{f, d, backward ? nullptr : out, nullptr, backward ? g : nullptr,
                      backward ? gf : nullptr, backward ? gd : nullptr};
    Pointers<es::bf16> hp{hf, hd, backward ? nullptr : hout, nullptr, backward ? hg : nullptr,
                          backward ? hgf : nullptr, backward ? hgd : nullptr};
    const int64_t bytes = k.scratch_bytes(s, half ? 2 : 4, backward);
    const int64_t rows = H, per_row = (C + 1) * W;
    const int64_t chunk = std::min<int64_t>((int64_t(1) << 16) / per_row, rows / (8 * g_threads));
    parallel(rows, chunk, [&] {
      void* scratch = nullptr;
      if (posix_memalign(&scratch, 64, size_t(bytes)) != 0) std::abort();
      std::shared_ptr<void> owner(scratch, std::free);
      return std::function<void(int64_t, int64_t)>([&k, &s, p, hp, half, owner](int64_t b, int64_t e) {
        if (half) {
          (hp.out ? k.forward_bf16 : k.backward_bf16)(s, hp, owner.get(), b, e);
        } else if (p.out) {
          k.forward_f32(s, p, owner.get(), b, e);
        } else {
          k.backward_f32(s, p, owner.get(), b, e);
        }
      });
    });
  };
  const std::string name = "C=" + std::to_string(C) + " " + std::to_string(H) + "x" + std::to_string(W) + " " + k +
                           (half ? " bf16" : "");
  cases.push_back({"warp fwd", name, [=](es::Isa isa) { run(isa, false); }});
  cases.push_back({"warp bwd", name, [=](es::Isa isa) { run(isa, true); }});
}

void add_smoothness(std::vector<Case>& cases, int64_t H, int64_t W) {
  using namespace es::smoothness;
  Shape s{1, H, W};
  float* d = randn(H * W, 1);
  float* e = randn(H * W, 2);
  float* gd = buffer(H * W);
  float* ge = buffer(H * W);
  auto table = [](es::Isa isa) -> const Kernels& {
    return isa == es::Isa::avx2 ? kernels<es::Isa::avx2>() : kernels<es::Isa::portable>();
  };
  const std::string name = std::to_string(H) + "x" + std::to_string(W);
  cases.push_back({"smoothness fwd", name, [=](es::Isa isa) {
                     const Kernels& k = table(isa);
                     std::vector<double> partial(kMaxForwardItems);
                     ForwardArgs<float> a{d, e, nullptr, -2.0f, 0, nullptr, partial.data(), nullptr};
                     // (the entry point's block size: ~8K pixels, at most kMaxForwardItems blocks)
                     a.rows_per_item = std::max<int64_t>((8192 + W - 1) / W, (H + kMaxForwardItems - 1) / kMaxForwardItems);
                     const int64_t n = (H + a.rows_per_item - 1) / a.rows_per_item;
                     parallel(n, (n + g_threads - 1) / g_threads,
                              [&] { return [&](int64_t b, int64_t end) { k.forward_f32(s, a, b, end); }; });
                   }});
  cases.push_back({"smoothness bwd", name, [=](es::Isa isa) {
                     const Kernels& k = table(isa);
                     BackwardArgs<float> a{d, e, nullptr, -2.0f, std::max<int64_t>((16384 + W - 1) / W, 8),
                                           nullptr, 1.0f / float(H * W), gd, ge};
                     const int64_t n = (H + a.rows_per_item - 1) / a.rows_per_item;
                     parallel(n, (n + g_threads - 1) / g_threads,
                              [&] { return [&](int64_t b, int64_t end) { k.backward_f32(s, a, b, end); }; });
                   }});
}

}  // namespace

int main(int argc, char** argv) {
  g_threads = argc > 1 ? std::atoi(argv[1]) : 2;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 15;
  const char* only = argc > 3 ? argv[3] : "";
  std::vector<Case> cases;
  const std::string sel(only);
  if (sel.empty() || sel == "correlation") {
    add_correlation(cases, "main", 128, 272, 480, 96, 0, 1);
    add_correlation(cases, "residual", 32, 544, 960, 10, -10, 1);
    add_correlation(cases, "group-wise", 320, 64, 128, 47, 0, 40);
  }
  if (sel.empty() || sel == "warp") {
    for (const char* kind : {"constant", "smooth", "rough"}) add_warp(cases, 32, 544, 960, kind);
    add_warp(cases, 128, 272, 480, "smooth");
  }
  if (sel == "warp-bf16") {  // float32 and bfloat16 at the full size
    for (const char* kind : {"constant", "smooth", "rough"}) {
      add_warp(cases, 32, 544, 960, kind);
      add_warp(cases, 32, 544, 960, kind, true);
    }
  }
  if (sel == "warp-quick") {  // the quick sizes of the benchmark report
    for (const char* kind : {"constant", "smooth", "rough"}) add_warp(cases, 32, 136, 240, kind);
    for (const char* kind : {"constant", "smooth", "rough"}) add_warp(cases, 64, 68, 120, kind);
  }
  if (sel.empty() || sel == "smoothness") add_smoothness(cases, 544, 960);
  if (argc > 4) {  // only the cases whose name contains argv[4]
    const std::string part(argv[4]);
    cases.erase(std::remove_if(cases.begin(), cases.end(),
                               [&](const Case& c) { return (c.op + " " + c.name).find(part) == std::string::npos; }),
                cases.end());
  }
  const es::Isa paths[] = {es::Isa::portable, es::Isa::avx2};
  std::printf("| op | case | portable ms | avx2 ms | avx2 / portable |\n|---|---|---|---|---|\n");
  for (const Case& c : cases) {
    std::vector<double> t[2];
    for (int i = 0; i < 2; ++i) c.run(paths[i]);  // warm-up
    for (int rep = 0; rep < reps; ++rep)
      for (int i = 0; i < 2; ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        c.run(paths[i]);
        t[i].push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      }
    double med[2];
    for (int i = 0; i < 2; ++i) {
      std::sort(t[i].begin(), t[i].end());
      med[i] = t[i][t[i].size() / 2];
    }
    std::printf("| %s | %s | %.3f | %.3f | %.2f |\n", c.op.c_str(), c.name.c_str(), med[0], med[1], med[1] / med[0]);
    std::fflush(stdout);
  }
  return 0;
}
