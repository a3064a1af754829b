#pragma once
// Accumulates the steady-clock time of a scope into a double when given one (scl bench
// --profile); with nullptr it does nothing but test the pointer, so a profiled hot path costs one
// predictable branch when profiling is off.
#include <chrono>

namespace scl {

class Stopwatch {
 public:
  explicit Stopwatch(double* seconds) : seconds_(seconds) {
    if (seconds_ != nullptr) start_ = std::chrono::steady_clock::now();
  }
  ~Stopwatch() {
    if (seconds_ != nullptr)
      *seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  Stopwatch(const Stopwatch&) = delete;
  Stopwatch& operator=(const Stopwatch&) = delete;

 private:
  double* seconds_;
  std::chrono::steady_clock::time_point start_{};
};

}  // namespace scl
