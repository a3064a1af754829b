#pragma once
// What the CPU running the process offers, for the few loops that have a wider build chosen at
// run time (lib/interval's enclosure, lib/agent's fold and sums). Those builds give bitwise the
// results of the default one, so the choice changes speed only.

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

}  // namespace scl
