// How this CPU takes the store patterns of the kernels' large outputs: S interleaved
// output streams (a correlation writes one per displacement plane, a warp one per
// channel of a group), each visited in turn with one 32-byte vector (half a cache
// line) or with two (a whole line), as plain or as non-temporal (streaming) stores.
// Single-threaded; prints GB/s of output written.
//
//   g++ -O2 -mavx2 -o /tmp/stream_stores bench/stream_stores.cpp && /tmp/stream_stores
//
// (A stand-alone harness, about a minute: its figures are quoted in the store-policy
// comments of csrc/correlation1d/tuning.h and csrc/disparity_warp/tuning.h.)
#include <immintrin.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>

namespace {

constexpr size_t kBytes = size_t(128) << 20;  // far beyond the last-level cache

template <bool kStream, int kPerVisit>
void write(float* out, size_t n, int streams) {
  // Stream s owns the contiguous part [s * n / streams, (s + 1) * n / streams).
  const size_t part = n / streams / 16 * 16;
  const __m256 v = _mm256_set1_ps(1.0f);
  for (size_t i = 0; i < part; i += 8 * kPerVisit) {
    for (int s = 0; s < streams; ++s) {
      float* p = out + s * part + i;
      for (int k = 0; k < kPerVisit; ++k) {
        if (kStream) {
          _mm256_stream_ps(p + 8 * k, v);
        } else {
          _mm256_store_ps(p + 8 * k, v);
        }
      }
    }
  }
  _mm_sfence();
}

template <bool kStream, int kPerVisit>
double gbps(float* out, size_t n, int streams) {
  write<kStream, kPerVisit>(out, n, streams);  // fault the pages in
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    write<kStream, kPerVisit>(out, n, streams);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double rate = double(n / streams / 16 * 16 * streams) * 4 / s / 1e9;
    best = rate > best ? rate : best;
  }
  return best;
}

}  // namespace

int main() {
  float* out = static_cast<float*>(std::aligned_alloc(64, kBytes));
  const size_t n = kBytes / 4;
  std::printf("| streams | plain, 32 B a visit | plain, 64 B | streaming, 32 B a visit | streaming, 64 B |\n");
  std::printf("|---|---|---|---|---|\n");
  for (int streams : {1, 4, 8, 21, 48, 97}) {
    std::printf("| %d | %.1f | %.1f | %.1f | %.1f |\n", streams, gbps<false, 1>(out, n, streams),
                gbps<false, 2>(out, n, streams), gbps<true, 1>(out, n, streams),
                gbps<true, 2>(out, n, streams));
  }
  std::free(out);
  return 0;
}
