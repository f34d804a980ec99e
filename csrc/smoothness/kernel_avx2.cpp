// The smoothness kernels compiled for the avx2 path.
#pragma GCC target("avx2,fma,bmi,bmi2,f16c")
#define ES_ISA_NS isa_avx2
#define ES_SIMD_LEVEL 1
#include "smoothness/kernel_impl.h"

namespace edgestereo {
namespace smoothness {
const Kernels kernels_avx2 = isa_avx2::kernels;
}  // namespace smoothness
}  // namespace edgestereo
