// The correlation kernels compiled for the avx2 path.
#pragma GCC target("avx2,fma,bmi,bmi2,f16c")
#include "simd/avx2.h"
#define ES_ISA_NS isa_avx2
#define ES_SIMD_NS avx2
#include "correlation1d/kernel_impl.h"

namespace edgestereo {
namespace correlation1d {
const Kernels kernels_avx2 = isa_avx2::kernels;
}  // namespace correlation1d
}  // namespace edgestereo
