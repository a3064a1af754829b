// Definitions behind alloc_guard.hpp and alloc_guard_impl.hpp: the eigen_assert handler, the
// replaced global operator new/delete (every replaceable form, all on malloc/free) and the
// forbidden-allocation scopes. A forbidden allocation prints a backtrace (the first few only;
// the binary is linked with -rdynamic so the frames have names; c++filt demangles them).
#include <execinfo.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include <Eigen/Core>

#include "alloc_guard_impl.hpp"

namespace scl_test {
namespace {

bool g_forbidden = false;
bool g_report = true;
long g_eigen = 0;
long g_news = 0;
int g_reports = 0;  // backtraces printed in the current scope
constexpr int kMaxReports = 3;

void report(const char* what, std::size_t bytes) {
  if (!g_report || g_reports >= kMaxReports) return;
  ++g_reports;
  char line[160];
  const int len = std::snprintf(line, sizeof line,
                                "no_malloc: forbidden heap allocation (%s, %zu bytes) at:\n", what,
                                bytes);
  if (len > 0) (void)!::write(STDERR_FILENO, line, static_cast<std::size_t>(len));
  void* frames[48];
  const int n = ::backtrace(frames, 48);
  ::backtrace_symbols_fd(frames, n, STDERR_FILENO);
}

// backtrace() loads libgcc on its first call, which allocates: do it before any scope opens.
const bool g_backtrace_ready = [] {
  void* frame[1];
  return ::backtrace(frame, 1) >= 0;
}();

void* counted_alloc(std::size_t n, std::size_t align) noexcept {
  if (g_forbidden) {
    ++g_news;
    report("operator new", n);
  }
  if (n == 0) n = 1;
  if (align <= alignof(std::max_align_t)) return std::malloc(n);
  void* p = nullptr;
  return ::posix_memalign(&p, align, n) == 0 ? p : nullptr;
}

void* must_alloc(std::size_t n, std::size_t align) {
  if (void* p = counted_alloc(n, align)) return p;
  throw std::bad_alloc();
}

}  // namespace

void eigen_assert_failed(const char* expr, const char* file, int line) {
  if (std::strstr(expr, "heap allocation is forbidden") != nullptr) {
    ++g_eigen;
    report("Eigen", 0);
    return;  // let the allocation proceed: one run lists every offending site
  }
  std::fprintf(stderr, "%s:%d: eigen_assert(%s) failed\n", file, line, expr);
  std::abort();
}

long eigen_allocations() { return g_eigen; }
long new_allocations() { return g_news; }

NoAllocation::NoAllocation(bool report) : eigen_before_(g_eigen), news_before_(g_news) {
  (void)g_backtrace_ready;
  g_reports = 0;
  g_report = report;
  g_forbidden = true;
  Eigen::internal::set_is_malloc_allowed(false);
}

NoAllocation::~NoAllocation() {
  Eigen::internal::set_is_malloc_allowed(true);
  g_forbidden = false;
  g_report = true;
}

void Window::open() {
  if (open_) return;
  open_ = true;
  ++openings;
  eigen_before_ = g_eigen;
  news_before_ = g_news;
  if (openings == 1) g_reports = 0;
  g_report = report;
  g_forbidden = true;
  Eigen::internal::set_is_malloc_allowed(false);
}

void Window::close() {
  if (!open_) return;
  Eigen::internal::set_is_malloc_allowed(true);
  g_forbidden = false;
  g_report = true;
  open_ = false;
  eigen += g_eigen - eigen_before_;
  news += g_news - news_before_;
}

}  // namespace scl_test

// ---- the replaceable global allocation functions ----
void* operator new(std::size_t n) { return scl_test::must_alloc(n, 0); }
void* operator new[](std::size_t n) { return scl_test::must_alloc(n, 0); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return scl_test::counted_alloc(n, 0); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return scl_test::counted_alloc(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return scl_test::must_alloc(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return scl_test::must_alloc(n, static_cast<std::size_t>(a)); }
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return scl_test::counted_alloc(n, static_cast<std::size_t>(a));
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return scl_test::counted_alloc(n, static_cast<std::size_t>(a));
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
