// What bench/correlation_timing.cpp and bench/kernel_timing.cpp share: work items handed
// out in chunks to g_threads threads from a shared counter (as csrc/parallel.h does), and
// 2 MB-aligned, faulted-in buffers (so no page fault lands inside a timed call).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <thread>
#include <vector>

inline int g_threads = 2;

// body(begin, end) over items [0, n) in chunks, on g_threads threads; make() once per
// thread gives that thread's body (so a body may own per-thread scratch).
inline void parallel(int64_t n, int64_t chunk,
                     const std::function<std::function<void(int64_t, int64_t)>()>& make) {
  std::atomic<int64_t> next{0};
  chunk = std::max<int64_t>(chunk, 1);
  auto work = [&] {
    auto body = make();
    for (;;) {
      const int64_t b = next.fetch_add(chunk);
      if (b >= n) break;
      body(b, std::min(n, b + chunk));
    }
  };
  std::vector<std::thread> ts;
  for (int t = 1; t < g_threads; ++t) ts.emplace_back(work);
  work();
  for (auto& t : ts) t.join();
}

template <class E = float>
E* buffer(int64_t n) {
  void* p = nullptr;
  if (posix_memalign(&p, size_t(2) << 20, size_t(std::max<int64_t>(n, 1)) * sizeof(E)) != 0) std::abort();
  std::memset(p, 0, size_t(n) * sizeof(E));
  return static_cast<E*>(p);
}
