// The disparity-warp kernels compiled for the portable path (scalar code).

#define ES_ISA_NS isa_portable
#define ES_WARP_SIMD 0
#include "disparity_warp/kernel_impl.h"

namespace edgestereo {
namespace disparity_warp {
const Kernels kernels_portable = isa_portable::kernels;
}  // namespace disparity_warp
}  // namespace edgestereo
