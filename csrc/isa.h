// Run-time choice of the SIMD path. Every kernel is compiled once per ISA (see
// csrc/<op>/kernel_<isa>.cpp); the active path is the best one this CPU supports,
// lowered by EDGESTEREO_OPS_ISA=portable|avx2|avx512 at load time or by
// set_cpu_capability() at run time (tests use that to cover every path).
#pragma once

#include <string>

// The x86 paths (kernel_avx2.cpp, kernel_avx512.cpp) are compiled only for x86-64
// (setup.py picks the kernel files per architecture).
#if defined(__x86_64__) || defined(_M_X64)
#define ES_ARCH_X86 1
#else
#define ES_ARCH_X86 0
#endif

namespace edgestereo {

enum class Isa : int { portable = 0, avx2 = 1, avx512 = 2 };

Isa best_supported_isa();
Isa active_isa();
const char* isa_name(Isa isa);
// Selects `name` (must be supported by this CPU); returns the previous path's name.
std::string set_active_isa(const std::string& name);

// Picks the table of kernel entry points that matches the active path. Each op
// names its tables through ES_KERNEL_TABLES(prefix), which lists only the paths
// compiled for this architecture.
#if ES_ARCH_X86
template <class Kernels>
const Kernels& select_kernels(const Kernels& portable, const Kernels& avx2,
                              const Kernels& avx512) {
  switch (active_isa()) {
    case Isa::avx512: return avx512;
    case Isa::avx2: return avx2;
    default: return portable;
  }
}
#define ES_KERNEL_TABLES(prefix) prefix##portable, prefix##avx2, prefix##avx512
#else
template <class Kernels>
const Kernels& select_kernels(const Kernels& portable) {
  return portable;
}
#define ES_KERNEL_TABLES(prefix) prefix##portable
#endif

}  // namespace edgestereo
