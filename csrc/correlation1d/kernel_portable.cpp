// The correlation kernels compiled for the portable path.

#define ES_ISA_NS isa_portable
#include "correlation1d/kernel_impl.h"

namespace edgestereo {
namespace correlation1d {
const Kernels kernels_portable = isa_portable::kernels;
}  // namespace correlation1d
}  // namespace edgestereo
