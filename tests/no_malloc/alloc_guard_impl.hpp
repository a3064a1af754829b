#pragma once
// The test side of alloc_guard.hpp: a scope in which heap allocation is forbidden, for Eigen
// (through EIGEN_RUNTIME_NO_MALLOC) and for everything else that allocates through operator new
// (std::vector growth, std::string, std::function, ...; replaced in alloc_guard.cpp).
namespace scl_test {

/// Allocations seen while a NoAllocation scope was open (since program start).
long eigen_allocations();
long new_allocations();

/// Forbids heap allocation for its lifetime. Not nestable; single-threaded use only. Inside the
/// scope nothing may allocate, not even Catch2's assertion macros: check afterwards.
class NoAllocation {
 public:
  /// `report`: print a backtrace of the first few forbidden allocations.
  explicit NoAllocation(bool report = true);
  ~NoAllocation();
  NoAllocation(const NoAllocation&) = delete;
  NoAllocation& operator=(const NoAllocation&) = delete;
  long eigen() const { return eigen_allocations() - eigen_before_; }
  long news() const { return new_allocations() - news_before_; }

 private:
  long eigen_before_, news_before_;
};

/// Opens and closes a forbidden-allocation window from callbacks (e.g. the stage runner's
/// progress hook), accumulating what happened inside.
class Window {
 public:
  void open();
  void close();
  bool is_open() const { return open_; }
  bool report{true};  ///< print a backtrace of the first few forbidden allocations
  long eigen{0}, news{0}, openings{0};

 private:
  bool open_{false};
  long eigen_before_{0}, news_before_{0};
};

}  // namespace scl_test
