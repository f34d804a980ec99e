#include "output_cache.h"

#include <torch/csrc/stable/ops.h>

#include <cstdlib>
#include <list>
#include <mutex>
#include <new>
#include <stdexcept>
#include <utility>

#include "common.h"

#ifdef __linux__
#include <sys/mman.h>
#endif

// torch >= 2.11's from_blob with a deleter (torch/csrc/stable/c/shim.h), declared
// here because the 2.10 target hides it; weak, so that a torch without it still
// loads the extension (the address is then null).
extern "C" __attribute__((weak)) AOTITorchError torch_from_blob(
    void* data, int64_t ndim, const int64_t* sizes_ptr, const int64_t* strides_ptr,
    int64_t storage_offset, int32_t dtype, int32_t device_type, int32_t device_index,
    AtenTensorHandle* ret, int32_t layout, const uint8_t* opaque_metadata,
    int64_t opaque_metadata_size, void (*deleter)(void* data, void* ctx), void* deleter_ctx);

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
  ES_CHECK_VALUE(end != v && *end == '\0' && mb >= 0,
                 "EDGESTEREO_OPS_CACHE_MB: expected a whole number of MiB >= 0, got '", v, "'");
  return int64_t(mb) << 20;
}

class Cache {
 public:
  Cache() : limit_(output_cache_available() ? limit_from_env() : 0) {}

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

// The deleter of a cached output: the buffer goes back to the cache (ctx = its size).
void give_back(void* p, void* bytes) { cache().give(p, reinterpret_cast<size_t>(bytes)); }

}  // namespace

bool output_cache_available() { return torch_from_blob != nullptr; }

Tensor empty_cpu(torch::headeronly::IntHeaderOnlyArrayRef sizes, ScalarType dtype) {
  return torch::stable::empty(sizes, dtype, torch::headeronly::Layout::Strided,
                              torch::stable::Device(torch::headeronly::DeviceType::CPU));
}

Tensor empty_output(torch::headeronly::IntHeaderOnlyArrayRef sizes, ScalarType dtype) {
  // The element count with overflow checks: the shape comes from the op's arguments.
  int64_t elements = 1;
  for (const int64_t s : sizes) {
    ES_CHECK_VALUE(s >= 0 && !__builtin_mul_overflow(elements, s, &elements),
                   "output: a tensor of shape ", Sizes{sizes}, " is too large");
  }
  const int32_t shim_dtype =
      torch::stable::detail::to<int32_t>(torch::stable::detail::from(dtype));
  const size_t nbytes = size_t(elements) * aoti_torch_dtype_element_size(shim_dtype);
  if (nbytes < kMinBytes || !output_cache_available()) return empty_cpu(sizes, dtype);
  int64_t strides[16];
  const int64_t ndim = static_cast<int64_t>(sizes.size());
  ES_CHECK_VALUE(ndim <= 16, "output: at most 16 dimensions, got ", ndim);
  for (int64_t i = ndim - 1, stride = 1; i >= 0; --i) {
    strides[i] = stride;
    stride *= sizes[i] > 1 ? sizes[i] : 1;
  }
  const size_t bytes = (nbytes + kPage - 1) / kPage * kPage;
  void* p = cache().take(bytes);
  AtenTensorHandle handle = nullptr;
  const AOTITorchError err = torch_from_blob(
      p, ndim, sizes.data(), strides, 0, shim_dtype, aoti_torch_device_type_cpu(), -1, &handle,
      aoti_torch_layout_strided(), nullptr, 0, &give_back, reinterpret_cast<void*>(bytes));
  if (err != TORCH_SUCCESS) {
    cache().give(p, bytes);
    throw std::runtime_error("output: torch_from_blob failed to wrap a cached buffer");
  }
  return Tensor(handle);
}

OutputCacheStats output_cache_stats() { return cache().stats(); }
void empty_output_cache() { cache().clear(); }
int64_t set_output_cache_limit(int64_t bytes) {
  ES_CHECK_VALUE(bytes >= 0, "limit: expected a number of bytes >= 0, got ", bytes);
  if (!output_cache_available()) {
    if (bytes > 0) {
      aoti_torch_warn(__func__, __FILE__, __LINE__,
                      "edgestereo_ops: the output cache needs torch >= 2.11 (from_blob with a "
                      "deleter); under this torch outputs are allocated fresh and the limit "
                      "stays 0");
    }
    return 0;
  }
  return cache().set_limit(bytes);
}

}  // namespace edgestereo
