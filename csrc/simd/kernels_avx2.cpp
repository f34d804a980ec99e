// Every op's kernels compiled for the avx2 path (x86-64 builds; elsewhere this file is empty). The other
// paths' files are this one with another ES_ISA: adding a path adds a backend
// header (csrc/simd/<isa>.h) and one such file, not one per op.
#if defined(__x86_64__) || defined(_M_X64)
#define ES_ISA ES_ISA_AVX2
#include "simd/ops.h"
#endif
