// The disparity-warp kernels compiled for the avx2 path.
#pragma GCC target("avx2,fma,bmi,bmi2,f16c")
#define ES_ISA_NS isa_avx2
#define ES_WARP_SIMD 2
#include "disparity_warp/kernel_impl.h"

namespace edgestereo {
namespace disparity_warp {
const Kernels kernels_avx2 = isa_avx2::kernels;
}  // namespace disparity_warp
}  // namespace edgestereo
