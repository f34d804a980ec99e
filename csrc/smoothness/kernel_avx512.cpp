// The smoothness kernels compiled for the avx512 path.
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma,bmi,bmi2,f16c")
// GCC 12 reports its own _mm512_undefined_pd() (inside max/min/scalef) as "maybe
// uninitialized": a known false positive of the intrinsics headers.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#define ES_ISA_NS isa_avx512
#define ES_SIMD_LEVEL 2
#include "smoothness/kernel_impl.h"

namespace edgestereo {
namespace smoothness {
const Kernels kernels_avx512 = isa_avx512::kernels;
}  // namespace smoothness
}  // namespace edgestereo
