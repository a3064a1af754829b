#pragma once
// Force-included (-include) first into every translation unit of test_no_malloc: the test
// sources and the lib/ sources compiled again into that binary. Every TU that includes Eigen
// must see the same definitions, or the linker may keep an unguarded copy of Eigen's inline
// allocator; hence one binary built entirely from sources, linked with no scl_* library.
//
// EIGEN_RUNTIME_NO_MALLOC makes Eigen's heap allocator call eigen_assert(is_malloc_allowed()).
// eigen_assert is defined here rather than left to Eigen, so it is active in every build type
// (Release defines NDEBUG, which would turn Eigen's own assert off): a forbidden heap allocation
// is counted and reported with a backtrace (the allocation then proceeds, so that one run shows
// every offending site); any other failed eigen_assert aborts as usual.
#define EIGEN_RUNTIME_NO_MALLOC

namespace scl_test {
void eigen_assert_failed(const char* expr, const char* file, int line);
}  // namespace scl_test

#define eigen_assert(x) \
  ((x) ? static_cast<void>(0) : ::scl_test::eigen_assert_failed(#x, __FILE__, __LINE__))
