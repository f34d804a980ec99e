// Every op's kernels compiled for the portable path (every architecture). The other
// paths' files are this one with another ES_ISA: adding a path adds a backend
// header (csrc/simd/<isa>.h) and one such file, not one per op.

#define ES_ISA ES_ISA_PORTABLE
#include "simd/ops.h"

