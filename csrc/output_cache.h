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
//
// A cached buffer becomes a tensor through the stable ABI's from_blob with a
// deleter (torch_from_blob, torch >= 2.11). The extension targets torch 2.10, so
// that function is looked up at load time as a weak symbol: under torch 2.10 the
// cache is unavailable and outputs are ordinary torch allocations.
#pragma once

#include <torch/csrc/stable/tensor.h>

#include <cstdint>

namespace edgestereo {

// An uninitialised contiguous CPU tensor, like torch::stable::empty(sizes, dtype).
torch::stable::Tensor empty_output(torch::headeronly::IntHeaderOnlyArrayRef sizes,
                                   torch::headeronly::ScalarType dtype);
// A plain (uncached) contiguous CPU tensor.
torch::stable::Tensor empty_cpu(torch::headeronly::IntHeaderOnlyArrayRef sizes,
                                torch::headeronly::ScalarType dtype);

struct OutputCacheStats {
  int64_t cached_bytes, cached_buffers, limit_bytes, hits, misses;
};
bool output_cache_available();  // false under a torch without torch_from_blob
OutputCacheStats output_cache_stats();
void empty_output_cache();
int64_t set_output_cache_limit(int64_t bytes);  // returns the previous limit

}  // namespace edgestereo
