// The one work scheduler of the ops (correlation, warp and smoothness all use it):
// items [0, items) are handed out in chunks from a shared counter to at most one
// worker per thread, rather than split evenly up front, so a thread slowed down by a
// busy core does not hold the other up. Every item is computed the same way
// whichever thread takes it, so results do not depend on the schedule (the kernels
// keep their items independent). The workers run on torch's own thread pool (the
// stable ABI's parallel_for), so torch.set_num_threads applies.
#pragma once

#include <torch/csrc/stable/ops.h>

#include <atomic>
#include <cstdint>

namespace edgestereo {

inline int64_t num_threads() { return static_cast<int64_t>(torch::stable::get_num_threads()); }

// make_worker() runs once per worker (per-thread set-up such as scratch) and
// returns the callable body(begin, end) that worker applies to its chunks.
template <class MakeWorker>
void parallel_chunks(int64_t items, int64_t chunk, const MakeWorker& make_worker) {
  if (items <= 0) return;
  chunk = chunk < 1 ? 1 : chunk;
  const int64_t threads = num_threads(), chunks = (items + chunk - 1) / chunk;
  std::atomic<int64_t> next{0};
  torch::stable::parallel_for(0, chunks < threads ? chunks : threads, 1, [&](int64_t, int64_t) {
    auto body = make_worker();
    for (;;) {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= items) break;
      body(begin, begin + chunk < items ? begin + chunk : items);
    }
  });
}

}  // namespace edgestereo
