// Times the avx2 correlation kernels alone, without torch and without the other ops
// (a rebuild takes ~30 s against the extension's minutes): for A/B runs of kernel
// changes, two builds of this file from two source trees run in turn.
//
//   g++ -std=c++17 -O3 -fno-math-errno -pthread -Icsrc -o /tmp/corr_timing \
//       bench/correlation_timing.cpp
//   /tmp/corr_timing [threads] [reps] [name part]
//
// Cases: the benchmark report's correlation shapes (main, residual, group-wise), forward
// and backward (both gradients), float32 and bfloat16, outputs reused between calls (as
// the output cache does), work items handed out in chunks from a shared counter (as
// csrc/parallel.h). Prints the median ms of each case.
#define ES_ISA ES_ISA_AVX2
#include "simd/simd.h"
#include "correlation1d/kernel_impl.h"
#include "timing_harness.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <vector>

namespace es = edgestereo;
using namespace es::correlation1d;

namespace {

// Roughly N(0, 1) values (a centred sum of 4 uniforms: the timing does not depend on
// the distribution, and std::normal_distribution takes seconds at these sizes).
template <class E>
E* randn(int64_t n, unsigned seed) {
  E* p = buffer<E>(n);
  uint64_t x = 0x9e3779b97f4a7c15ull * (seed + 1);
  for (int64_t i = 0; i < n; ++i) {
    float u = 0;
    for (int j = 0; j < 4; ++j) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      u += float(x >> 40) * (1.0f / 16777216.0f);
    }
    p[i] = es::from_compute<E>((u - 2.0f) * 1.732f);
  }
  return p;
}

struct Case {
  std::string name;
  std::function<void()> run;
};

template <class E>
void add(std::vector<Case>& cases, const std::string& part, const char* name, const char* type, int64_t C,
         int64_t H, int64_t W, int64_t max_disp, int64_t min_disp, int64_t G) {
  const std::string base = std::string(name) + " " + type;
  if ((base + " fwd").find(part) == std::string::npos && (base + " bwd").find(part) == std::string::npos) return;
  const int64_t D = max_disp - min_disp + 1;
  Shape s{1, C, H, W, G, min_disp, 1, D};
  E* l = randn<E>(C * H * W, 1);
  E* r = randn<E>(C * H * W, 2);
  E* out = buffer<E>(G * D * H * W);
  E* g = randn<E>(G * D * H * W, 3);
  E* gl = buffer<E>(C * H * W);
  E* gr = buffer<E>(C * H * W);
  const Kernels& k = kernels<es::Isa::avx2>();
  auto chunk = [](int64_t items) { return std::min<int64_t>(8, items / (8 * g_threads)); };
  auto fwd = [=, &k] {
    Pointers<E> p{l, r, out, nullptr, nullptr, nullptr};
    const int64_t n = k.forward_items(s, sizeof(E));
    parallel(n, chunk(n), [&] {
      return [&](int64_t b, int64_t e) {
        if constexpr (std::is_same<E, float>::value) k.forward_f32(s, p, b, e); else k.forward_bf16(s, p, b, e);
      };
    });
  };
  auto bwd = [=, &k] {
    Pointers<E> p{l, r, nullptr, g, gl, gr};
    const int64_t n = k.backward_items(s, sizeof(E));
    parallel(n, chunk(n), [&] {
      return [&](int64_t b, int64_t e) {
        if constexpr (std::is_same<E, float>::value) k.backward_f32(s, p, b, e); else k.backward_bf16(s, p, b, e);
      };
    });
  };
  cases.push_back({base + " fwd", fwd});
  cases.push_back({base + " bwd", bwd});
}

}  // namespace

int main(int argc, char** argv) {
  g_threads = argc > 1 ? std::atoi(argv[1]) : 2;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 9;
  const std::string part = argc > 3 ? argv[3] : "";
  std::vector<Case> cases;
  add<float>(cases, part, "main", "f32", 128, 272, 480, 96, 0, 1);
  add<float>(cases, part, "residual", "f32", 32, 544, 960, 10, -10, 1);
  add<float>(cases, part, "group-wise", "f32", 320, 64, 128, 47, 0, 40);
  // The group-wise shape with 16 and 32 channels a group (store policy, see tuning.h).
  add<float>(cases, part, "gwc-c16", "f32", 320, 64, 128, 47, 0, 20);
  add<float>(cases, part, "gwc-c32", "f32", 320, 64, 128, 47, 0, 10);
  add<es::bf16>(cases, part, "main", "bf16", 128, 272, 480, 96, 0, 1);
  add<es::bf16>(cases, part, "residual", "bf16", 32, 544, 960, 10, -10, 1);
  for (const Case& c : cases) {
    if (c.name.find(part) == std::string::npos) continue;
    c.run();  // warm-up
    std::vector<double> t;
    for (int rep = 0; rep < reps; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      c.run();
      t.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(t.begin(), t.end());
    std::printf("%-28s %8.3f ms  (min %.3f)\n", c.name.c_str(), t[t.size() / 2], t[0]);
    std::fflush(stdout);
  }
  return 0;
}
