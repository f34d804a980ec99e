// Run-time choice of the SIMD path. Every op's kernels are compiled once per path
// (csrc/simd/kernels_<isa>.cpp); the active path is the best one this CPU supports,
// lowered by EDGESTEREO_OPS_ISA=portable|avx2|avx512|neon at load time or by
// set_cpu_capability() at run time (tests use that to cover every path).
//
// Torch-free: the per-path kernel files include it.
#pragma once

#include <string>
#include <type_traits>

// The paths as numbers, so that the preprocessor can test ES_ISA (the path a kernel
// file is compiled for: `#define ES_ISA ES_ISA_AVX2`) and C++ can turn it into the
// enum (Isa(ES_ISA)).
#define ES_ISA_PORTABLE 0
#define ES_ISA_AVX2 1
#define ES_ISA_AVX512 2
#define ES_ISA_NEON 3

// The paths this build compiles kernels for, each X(name) with Isa::name and
// csrc/simd/<name>.h. Portable everywhere; the x86 paths (csrc/simd/kernels_avx2.cpp,
// kernels_avx512.cpp) on x86-64 only, neon (kernels_neon.cpp) on AArch64 only:
// setup.py picks the kernel files per architecture. A build may leave a path out
// (EDGESTEREO_ISAS, see setup.py: the sanitizer run builds only the paths its CPU runs);
// setup.py then defines ES_WITHOUT_<PATH> and the path is reported as unsupported.
#if defined(__x86_64__) || defined(_M_X64)
#define ES_ARCH_X86 1
#define ES_ARCH_ARM 0
#elif defined(__aarch64__)
#define ES_ARCH_X86 0
#define ES_ARCH_ARM 1
#else
#define ES_ARCH_X86 0
#define ES_ARCH_ARM 0
#endif
#if ES_ARCH_X86 && !defined(ES_WITHOUT_AVX2)
#define ES_X_AVX2(X) X(avx2)
#else
#define ES_X_AVX2(X)
#endif
#if ES_ARCH_X86 && !defined(ES_WITHOUT_AVX512)
#define ES_X_AVX512(X) X(avx512)
#else
#define ES_X_AVX512(X)
#endif
#if ES_ARCH_ARM && !defined(ES_WITHOUT_NEON)
#define ES_X_NEON(X) X(neon)
#else
#define ES_X_NEON(X)
#endif
#define ES_COMPILED_ISAS(X) X(portable) ES_X_AVX2(X) ES_X_AVX512(X) ES_X_NEON(X)

namespace edgestereo {

enum class Isa : int {
  portable = ES_ISA_PORTABLE,
  avx2 = ES_ISA_AVX2,
  avx512 = ES_ISA_AVX512,
  neon = ES_ISA_NEON,
};

Isa best_supported_isa();
Isa active_isa();
// Whether this build has `isa` and this CPU runs it (portable: always).
bool isa_supported(Isa isa);
const char* isa_name(Isa isa);
// Selects `name` (must be supported by this CPU); returns the previous path's name.
std::string set_active_isa(const std::string& name);


// Calls f(std::integral_constant<Isa, I>) for the compiled path I == isa (the
// portable one for a path this build does not compile).
template <class F>
decltype(auto) with_isa(Isa isa, F&& f) {
  switch (isa) {
#define ES_ISA_CASE(name) \
  case Isa::name:         \
    return f(std::integral_constant<Isa, Isa::name>());
    ES_COMPILED_ISAS(ES_ISA_CASE)
#undef ES_ISA_CASE
    default:
      return f(std::integral_constant<Isa, Isa::portable>());
  }
}

}  // namespace edgestereo

// In an op's kernel.h, after its `struct Kernels`: the table of each compiled path,
// kernels<Isa::name>() (defined where csrc/simd/kernels_<name>.cpp compiles the op's
// kernel_impl.h), and kernels_for(isa). An entry point looks its table up once per
// call and takes everything from that one table.
#define ES_DECLARE_KERNEL_TABLES()                                                     \
  template <::edgestereo::Isa>                                                         \
  const Kernels& kernels();                                                            \
  ES_COMPILED_ISAS(ES_DECLARE_KERNEL_TABLE_OF)                                         \
  inline const Kernels& kernels_for(::edgestereo::Isa isa) {                           \
    return ::edgestereo::with_isa(                                                     \
        isa, [](auto i) -> const Kernels& { return kernels<decltype(i)::value>(); }); \
  }
#define ES_DECLARE_KERNEL_TABLE_OF(name) \
  template <>                            \
  const Kernels& kernels<::edgestereo::Isa::name>();

// At the end of an op's kernel_impl.h: the definition of that declaration for the path
// being compiled, from the table `table` of the path's namespace.
#define ES_DEFINE_KERNEL_TABLE(table)               \
  template <>                                       \
  const Kernels& kernels<::edgestereo::Isa(ES_ISA)>() { \
    return table;                                   \
  }
