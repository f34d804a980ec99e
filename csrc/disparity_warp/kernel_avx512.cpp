// The disparity-warp kernels compiled for the avx512 path.
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma,bmi,bmi2,f16c")
// GCC 12 flags _mm512_undefined_epi32() inside _mm512_cvtepu8_epi32 (a false positive).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#define ES_ISA_NS isa_avx512
#define ES_WARP_SIMD 3
#include "disparity_warp/kernel_impl.h"

namespace edgestereo {
namespace disparity_warp {
const Kernels kernels_avx512 = isa_avx512::kernels;
}  // namespace disparity_warp
}  // namespace edgestereo
