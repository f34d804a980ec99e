// The correlation kernels compiled for the portable path.

#include "simd/portable.h"
#define ES_ISA_NS isa_portable
#define ES_SIMD_NS portable
#include "correlation1d/kernel_impl.h"

namespace edgestereo {
namespace correlation1d {
const Kernels kernels_portable = isa_portable::kernels;
}  // namespace correlation1d
}  // namespace edgestereo
