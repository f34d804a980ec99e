// Large op outputs (cost volumes, warped features, their gradients) come from a
// small cache of freed buffers instead of fresh memory. glibc serves allocations
// above 32 MiB straight from the kernel and hands them back on free, so every call
// would fault its output in page by page: at 544 x 960 that costs as much as the
// arithmetic. A cached buffer is already mapped; a new one is 2 MiB aligned with a
// transparent-huge-page hint (512x fewer faults where the system allows it).
//
// The cache keeps at most a limit of freed bytes (EDGESTEREO_OPS_CACHE_MB, default
// 1024, 0 in sanitizer builds; 0 turns it off), evicting the oldest buffers first; the Python side exposes
// the statistics, the limit and empty_output_cache(), like torch.cuda's caching
// allocator. Buffers are reused only for the exact same (page-rounded) size.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>

namespace edgestereo {

// An uninitialised contiguous CPU tensor, like at::empty(sizes, options).
at::Tensor empty_output(at::IntArrayRef sizes, const at::TensorOptions& options);

struct OutputCacheStats {
  int64_t cached_bytes, cached_buffers, limit_bytes, hits, misses;
};
OutputCacheStats output_cache_stats();
void empty_output_cache();
int64_t set_output_cache_limit(int64_t bytes);  // returns the previous limit

}  // namespace edgestereo
