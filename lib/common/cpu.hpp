#pragma once
// What the CPU running the process offers, for the few loops that have a wider build chosen at
// run time (lib/interval's enclosure, lib/agent's fold and sums, common/sha256.hpp's compress).
// Those builds give bitwise the results of the default one, so the choice changes speed only.

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <cpuid.h>
#endif

namespace scl {

/// Whether the CPU has AVX2 (x86-64 with GCC or Clang; false elsewhere). Read once.
inline bool cpu_has_avx2() {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  static const bool available = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
  }();
  return available;
#else
  return false;
#endif
}

/// Whether the CPU has the SHA extensions (SHA-NI: sha256rnds2, sha256msg1/2) together with the
/// SSSE3 and SSE4.1 that their use in common/sha256.hpp needs (x86-64 with GCC or Clang; false
/// elsewhere). Read once, from CPUID: clang's __builtin_cpu_supports does not know "sha".
inline bool cpu_has_sha() {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  static const bool available = [] {
    unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
    if (__get_cpuid(1, &eax, &ebx, &ecx, &edx) == 0) return false;
    const bool ssse3 = (ecx & (1u << 9)) != 0;    // leaf 1 ECX bit 9
    const bool sse41 = (ecx & (1u << 19)) != 0;   // leaf 1 ECX bit 19
    if (__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) == 0) return false;
    const bool sha = (ebx & (1u << 29)) != 0;     // leaf 7 subleaf 0 EBX bit 29
    return ssse3 && sse41 && sha;
  }();
  return available;
#else
  return false;
#endif
}

}  // namespace scl
