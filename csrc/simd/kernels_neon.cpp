// Every op's kernels compiled for the neon path (AArch64 builds; elsewhere this file
// is empty). The other paths' files are this one with another ES_ISA.
#if defined(__aarch64__)
#define ES_ISA ES_ISA_NEON
#include "simd/ops.h"
#endif
