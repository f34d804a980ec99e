#include "isa.h"

#include <atomic>
#include <cstdlib>

#include "common.h"

namespace edgestereo {
namespace {

Isa parse(const std::string& name, bool* ok) {
  *ok = true;
  if (name == "portable") return Isa::portable;
  if (name == "avx2") return Isa::avx2;
  if (name == "avx512") return Isa::avx512;
  if (name == "neon") return Isa::neon;
  *ok = false;
  return Isa::portable;
}

// The best path this CPU runs, whatever the build compiles.
Isa detect_cpu() {
#if ES_ARCH_X86
  // __builtin_cpu_supports also checks that the OS saves the wider registers.
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
      __builtin_cpu_supports("fma")) {
    return Isa::avx512;
  }
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return Isa::avx2;
#endif
#if ES_ARCH_ARM
  // Advanced SIMD (with double lanes, FMA and tbl) is architectural on AArch64.
  return Isa::neon;
#endif
  // Other architectures have only the portable path.
  return Isa::portable;
}

bool cpu_runs(Isa isa) {
  static const Isa best = detect_cpu();
  switch (isa) {
    case Isa::portable: return true;
    // The x86 paths are ordered: a CPU with avx512 runs avx2 as well.
    case Isa::avx2:
    case Isa::avx512: return ES_ARCH_X86 && int(isa) <= int(best);
    case Isa::neon: return ES_ARCH_ARM && best == Isa::neon;
  }
  return false;
}

// Whether this build has the path's kernels (a build may leave one out: EDGESTEREO_ISAS).
bool compiled(Isa isa) {
#define ES_IS_COMPILED(name) \
  if (isa == Isa::name) return true;
  ES_COMPILED_ISAS(ES_IS_COMPILED)
#undef ES_IS_COMPILED
  return false;
}

Isa detect() {
  for (Isa isa : {Isa::avx512, Isa::avx2, Isa::neon}) {
    if (compiled(isa) && cpu_runs(isa)) return isa;
  }
  return Isa::portable;
}

Isa initial() {
  Isa best = detect();
  const char* env = std::getenv("EDGESTEREO_OPS_ISA");
  if (env == nullptr || *env == '\0') return best;
  bool ok = false;
  Isa wanted = parse(env, &ok);
  // An unknown or unsupported request must not crash the import: fall back to the
  // best path (cpu_capability() then shows what runs).
  if (!ok || !isa_supported(wanted)) return best;
  return wanted;
}

std::atomic<int>& active() {
  static std::atomic<int> value{static_cast<int>(initial())};
  return value;
}

}  // namespace

Isa best_supported_isa() {
  static const Isa best = detect();
  return best;
}

bool isa_supported(Isa isa) { return compiled(isa) && cpu_runs(isa); }

Isa active_isa() { return static_cast<Isa>(active().load(std::memory_order_relaxed)); }

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::avx512: return "avx512";
    case Isa::avx2: return "avx2";
    case Isa::neon: return "neon";
    default: return "portable";
  }
}

std::string set_active_isa(const std::string& name) {
  bool ok = false;
  Isa wanted = parse(name, &ok);
  ES_CHECK_VALUE(ok, "isa: expected one of 'portable', 'avx2', 'avx512', 'neon', got '", name, "'");
  ES_CHECK_VALUE(cpu_runs(wanted), "isa: '", name, "' is not supported by this CPU (best: '",
                 isa_name(best_supported_isa()), "')");
  ES_CHECK_VALUE(compiled(wanted), "isa: '", name,
                 "' was left out of this build (EDGESTEREO_ISAS when it was built)");
  return isa_name(static_cast<Isa>(active().exchange(static_cast<int>(wanted))));
}

}  // namespace edgestereo
