#pragma once
// Safe state space (SSS) growth and the index of visited safe states (thesis §5.3.3, §8.4.1;
// Mannucci et al. 2018).
#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <vector>

#include "interval/propagation.hpp"

namespace scl::safety {

/// Per restricted state: the FSS (outside is fatal) and the SSS, which starts empty and grows to
/// the hull of every measured state ± sensor reach that is not risky (risky: the reach touches
/// the FSS boundary).
class SafeSet {
 public:
  SafeSet(std::vector<int> restricted, Eigen::VectorXd fss_lower, Eigen::VectorXd fss_upper,
          Eigen::VectorXd reach);
  /// Grows the SSS with the measured state; returns whether the state is safe (not risky).
  bool observe(const Eigen::Ref<const Eigen::VectorXd>& X);
  /// The box [mid ± rad] lies inside the SSS on every restricted state.
  bool contains(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad) const {
    for (std::size_t i = 0; i < restricted_.size(); ++i) {
      const auto j = static_cast<Eigen::Index>(i);
      const int s = restricted_[i];
      // Outward-rounded ends, so the test is rigorous for a sound enclosure.
      if (!(interval::inf(mid(s), rad(s)) >= lower_(j) && interval::sup(mid(s), rad(s)) <= upper_(j)))
        return false;
    }
    return true;
  }
  const Eigen::VectorXd& lower() const { return lower_; }  ///< +inf while empty
  const Eigen::VectorXd& upper() const { return upper_; }  ///< −inf while empty
  const std::vector<int>& restricted() const { return restricted_; }
  bool in_fss(const Eigen::Ref<const Eigen::VectorXd>& x) const;  ///< true state outside the fatal bounds

 private:
  std::vector<int> restricted_;
  Eigen::VectorXd fss_lower_, fss_upper_, reach_, lower_, upper_;
};

/// Visited safe states on the closeness states, indexed by a grid of δ-cells in a fixed-size
/// open-addressing table (memory bounded, no allocation after construction; a cell keeps its
/// first per_cell states). A query box [mid ± rad] is "close" if some stored state v has
/// |v − mid| + rad <= δ on every closeness state, i.e. the box lies in v's δ-box.
/// By default only mid's own cell is searched, so the index is conservative: it never certifies
/// a box that is not inside a visited δ-box, and may miss one whose state lies in a neighbouring
/// cell. An earlier exact search over the neighbouring cells had, on the MSD safe curriculum of
/// its time (200 runs), raised the runs with FSS steps after a certificate from 1 to 7 and
/// lowered the stabilising rate after stage 3 from 93.5 % to 86 % (with the thesis' δ = 0.2 the
/// ergodicity argument is approximate: a visited state within δ may itself have been heading
/// for the wall). With `neighbours` the search is exact over the stored states: every cell that
/// can hold a v with |v − mid| <= δ − rad (at most 3 per closeness state, usually 1 or 2) is
/// probed. Measured on the current MSD safe curriculum (200 runs, issue 17): no run with FSS
/// steps and 100 % stabilising with either search; certified share of active steps in stage 3
/// 91.8 % (own cell) and 95.7 % (neighbours), and the neighbour search is faster (fewer failed
/// searches).
class VisitedIndex {
 public:
  VisitedIndex(std::vector<int> states, Eigen::VectorXd delta, int capacity_log2 = 14,
               int per_cell = 4, bool neighbours = false);
  void add(const Eigen::Ref<const Eigen::VectorXd>& X);
  bool close(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad) const;
  /// Narrowness: rad <= δ on every closeness state.
  bool narrow(const Eigen::Ref<const Eigen::VectorXd>& rad) const;
  std::int64_t size() const { return stored_; }
  bool neighbours() const { return neighbours_; }
  /// floor(x / δ), clamped to ±1e15; inv = fl(1/δ). Bit for bit the division's cell, with a
  /// multiplication where x·inv is not within rounding of an integer (safe_set.cpp).
  static std::int64_t cell_index(double x, double delta, double inv);

 private:
  std::uint64_t key(const Eigen::Ref<const Eigen::VectorXd>& X) const;
  /// Key of the cell with integer coordinates cell[0..k) (key(X) is key_of(floor(X/δ))).
  std::uint64_t key_of(const std::int64_t* cell) const;
  /// Whether a state stored in slot s lies within δ − rad of mid.
  bool slot_close(std::int64_t s, const Eigen::Ref<const Eigen::VectorXd>& mid,
                  const Eigen::Ref<const Eigen::VectorXd>& rad) const;
  std::int64_t find(std::uint64_t key) const;  ///< slot holding key, or -1
  std::int64_t insert(std::uint64_t key);      ///< slot for key (new if needed), -1 if full
  std::vector<int> states_;
  Eigen::VectorXd delta_, inv_delta_;  ///< δ and fl(1/δ) per closeness state
  std::int64_t capacity_;
  int per_cell_;
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint8_t> used_;
  std::vector<int> count_;
  /// capacity x per_cell x k, left uninitialised: a slot's first count_ entries are written
  /// before they are read, and the untouched pages of a large table cost nothing.
  std::unique_ptr<double[]> reps_;
  std::int64_t cells_{0}, stored_{0};
  bool neighbours_{false};
  /// Scratch of close() with neighbours: per closeness state the cell range and the odometer.
  mutable std::vector<std::int64_t> lo_, hi_, cell_;
};

}  // namespace scl::safety
