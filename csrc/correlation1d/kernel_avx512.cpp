// The correlation kernels compiled for the avx512 path.
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma,bmi,bmi2,f16c")
#include "simd/avx512.h"
#define ES_ISA_NS isa_avx512
#define ES_SIMD_NS avx512
#include "correlation1d/kernel_impl.h"

namespace edgestereo {
namespace correlation1d {
const Kernels kernels_avx512 = isa_avx512::kernels;
}  // namespace correlation1d
}  // namespace edgestereo
