#include "output_cache.h"

#include <ATen/ops/empty.h>
#include <ATen/ops/from_blob.h>
#include <c10/util/Exception.h>
#include <c10/util/accumulate.h>

#include <cstdlib>
#include <list>
#include <mutex>
#include <new>
#include <utility>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace edgestereo {
namespace {

constexpr size_t kPage = size_t(4) << 10;
constexpr size_t kHuge = size_t(2) << 20;
// Smaller outputs: glibc's heap already reuses them (its mmap threshold adapts up to 32 MiB).
constexpr size_t kMinBytes = size_t(4) << 20;

int64_t limit_from_env() {
#ifdef EDGESTEREO_NO_OUTPUT_CACHE
  // Sanitizer builds: off unless asked for, so every buffer is freed at once and a
  // use after free is caught.
  const int64_t fallback = 0;
#else
  const int64_t fallback = int64_t(1024) << 20;
#endif
  const char* v = std::getenv("EDGESTEREO_OPS_CACHE_MB");
  if (v == nullptr || *v == '\0') return fallback;
  char* end = nullptr;
  const long long mb = std::strtoll(v, &end, 10);
  TORCH_CHECK_VALUE(end != v && *end == '\0' && mb >= 0,
                    "EDGESTEREO_OPS_CACHE_MB: expected a whole number of MiB >= 0, got '", v, "'");
  return int64_t(mb) << 20;
}

class Cache {
 public:
  Cache() : limit_(limit_from_env()) {}

  void* take(size_t bytes) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (auto it = free_.begin(); it != free_.end(); ++it) {
        if (it->first == bytes) {
          void* p = it->second;
          free_.erase(it);
          cached_ -= bytes;
          ++hits_;
          return p;
        }
      }
      ++misses_;
    }
    void* p = nullptr;  // (posix_memalign: aligned_alloc wants a size multiple of the alignment)
    if (posix_memalign(&p, kHuge, bytes) != 0 || p == nullptr) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    madvise(p, bytes, MADV_HUGEPAGE);  // a hint; harmless where THP is off
#endif
    return p;
  }

  void give(void* p, size_t bytes) {
    List evicted;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (int64_t(bytes) > limit_) {
        evicted.emplace_back(bytes, p);
      } else {
        free_.emplace_back(bytes, p);
        cached_ += bytes;
        evict_locked(limit_, evicted);
      }
    }
    release(evicted);
  }

  OutputCacheStats stats() {
    std::lock_guard<std::mutex> lock(mutex_);
    return {int64_t(cached_), int64_t(free_.size()), limit_, hits_, misses_};
  }

  int64_t set_limit(int64_t bytes) {
    List evicted;
    int64_t previous;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      previous = limit_;
      limit_ = bytes;
      evict_locked(limit_, evicted);
    }
    release(evicted);
    return previous;
  }

  void clear() {
    List evicted;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      evict_locked(0, evicted);
    }
    release(evicted);
  }

 private:
  using List = std::list<std::pair<size_t, void*>>;  // (bytes, buffer), oldest first

  // With the lock held: moves the oldest buffers to `out` until at most `keep` bytes stay.
  void evict_locked(int64_t keep, List& out) {
    while (int64_t(cached_) > keep) {
      cached_ -= free_.front().first;
      out.splice(out.end(), free_, free_.begin());
    }
  }
  static void release(List& buffers) {  // outside the lock
    for (auto& e : buffers) std::free(e.second);
  }

  std::mutex mutex_;
  List free_;
  size_t cached_ = 0;
  int64_t limit_;
  int64_t hits_ = 0, misses_ = 0;
};

// Never destroyed: tensors may be freed during interpreter shutdown, after statics.
Cache& cache() {
  static Cache* c = new Cache();
  return *c;
}

}  // namespace

at::Tensor empty_output(at::IntArrayRef sizes, const at::TensorOptions& options) {
  const size_t nbytes = size_t(c10::multiply_integers(sizes)) * options.dtype().itemsize();
  if (nbytes < kMinBytes || !options.device().is_cpu()) return at::empty(sizes, options);
  const size_t bytes = (nbytes + kPage - 1) / kPage * kPage;
  void* p = cache().take(bytes);
  return at::from_blob(
      p, sizes, [bytes](void* q) { cache().give(q, bytes); }, options);
}

OutputCacheStats output_cache_stats() { return cache().stats(); }
void empty_output_cache() { cache().clear(); }
int64_t set_output_cache_limit(int64_t bytes) {
  TORCH_CHECK_VALUE(bytes >= 0, "limit: expected a number of bytes >= 0, got ", bytes);
  return cache().set_limit(bytes);
}

}  // namespace edgestereo
