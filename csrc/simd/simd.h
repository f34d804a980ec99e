// The SIMD layer: the only place in csrc/ with intrinsics. A kernel file sets ES_ISA
// to one of the ES_ISA_* numbers of csrc/isa.h and includes this header before any
// op code; it then has
//   - the `#pragma GCC target` of that path: the rest of the file is compiled for it;
//   - ES_ISA_NS, the path's namespace name (isa_portable, isa_avx2, ...), and kIsa;
//   - in namespace edgestereo::simd::ES_ISA_NS, the backend (csrc/simd/<isa>.h):
//     kBytes, kRegisters, stream_fence(), count_nonzero(), and Vec<float>,
//     Vec<double>, the same interface on every path (see below), plus the generic
//     math built on it (csrc/simd/math.h: exp);
//   - the storage types (csrc/half.h: bf16, fp16) and their conversions to the compute
//     types (csrc/simd/convert.h: compute_t<S>, Io<S>, convert_n).
//
// Vec<T>: R (a vector of N lanes of T), M (a lane mask), GI (gather offsets), PI (a
// two-source permute index), Acc (a double accumulator of R sums);
//   zero set1 iota | load/store (aligned) loadu/storeu, load_n/store_n (the first n
//   lanes; nothing else of memory is touched), load_part/store_part (lanes [lo, hi)),
//   stream (non-temporal, aligned), bcast | add sub mul fmadd min max abs floor round
//   sgn ldexp | lanes(n) bits(m) lt le gt ge eq ne (ordered but ne) both either any
//   count valid(bytes) select keep | reduce_min/max over a mask, acc_* | transpose
//   (N x N), index/gather (strided, from L1 buffers), perm_index/perm2/perm2z
//   (lane l <- element idx[l] of the 2N-element window (lo, hi)), store_index (lanes
//   as int64).
//
// Everything has internal linkage (anonymous namespaces): no inline function compiled
// for one path can be picked by the linker for another. For the same reason every
// standard header the op code uses is included here, before the target pragma: an
// inline function of a header first included after it would be compiled for that path
// and could be linked into the others.
#pragma once

#ifndef ES_ISA
#error "define ES_ISA (csrc/isa.h) before including simd/simd.h"
#endif

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <type_traits>

#include "half.h"
#include "isa.h"

#if ES_ISA == ES_ISA_PORTABLE
#define ES_ISA_NS isa_portable
#include "simd/portable.h"
#elif ES_ISA == ES_ISA_AVX2
#define ES_ISA_NS isa_avx2
#include <immintrin.h>
#pragma GCC target("avx2,fma,bmi,bmi2,f16c")
#include "simd/avx2.h"
#elif ES_ISA == ES_ISA_AVX512
#define ES_ISA_NS isa_avx512
#include <immintrin.h>
#pragma GCC target("avx512f,avx512bw,avx512dq,avx512vl,avx2,fma,bmi,bmi2,f16c")
// GCC 12 flags the self-initialised placeholder of its own _mm512_undefined_*()
// inside some intrinsics (roundscale, cvtt, cvtepu8, extract, max, min, scalef) as
// (maybe) uninitialized: a known false positive of the headers.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "simd/avx512.h"
#elif ES_ISA == ES_ISA_NEON
#define ES_ISA_NS isa_neon
#include <arm_neon.h>
#include "simd/neon.h"
#else
#error "ES_ISA: no backend for this path"
#endif

#include "simd/math.h"
#include "simd/convert.h"

namespace edgestereo {
namespace simd {
namespace ES_ISA_NS {
namespace {
constexpr Isa kIsa = Isa(ES_ISA);
}  // namespace
}  // namespace ES_ISA_NS
}  // namespace simd
}  // namespace edgestereo
