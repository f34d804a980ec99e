// The smoothness kernels compiled for the portable path (generic 16-byte vectors,
// baseline ISA: SSE2 on x86-64).
#define ES_ISA_NS isa_portable
#define ES_SIMD_LEVEL 0
#include "smoothness/kernel_impl.h"

namespace edgestereo {
namespace smoothness {
const Kernels kernels_portable = isa_portable::kernels;
}  // namespace smoothness
}  // namespace edgestereo
