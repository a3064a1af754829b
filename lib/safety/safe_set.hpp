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
/// open-addressing table (memory bounded, no allocation after construction). A query box
/// [mid ± rad] is "close" if some visited state v in mid's cell has |v − mid| + rad <= δ on every
/// closeness state, i.e. the box lies in v's δ-box. Only mid's own cell is searched, so the
/// index is conservative: it never certifies a box that is not inside a visited δ-box, and may
/// miss one whose state lies in a neighbouring cell. This is kept on purpose: an exact search
/// over the neighbouring cells was tried and, on the MSD safe curriculum (200 runs), raised the
/// runs with FSS steps after a certificate from 1 to 7 and lowered the stabilising rate after
/// stage 3 from 93.5 % to 86 %: with the thesis' δ = 0.2 the ergodicity argument is approximate
/// (a visited state within δ may itself have been heading for the wall), and the stricter
/// own-cell test rejects more of those certificates.
class VisitedIndex {
 public:
  VisitedIndex(std::vector<int> states, Eigen::VectorXd delta, int capacity_log2 = 14, int per_cell = 4);
  void add(const Eigen::Ref<const Eigen::VectorXd>& X);
  bool close(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad) const;
  /// Narrowness: rad <= δ on every closeness state.
  bool narrow(const Eigen::Ref<const Eigen::VectorXd>& rad) const;
  std::int64_t size() const { return stored_; }

 private:
  std::uint64_t key(const Eigen::Ref<const Eigen::VectorXd>& X) const;
  std::int64_t find(std::uint64_t key) const;  ///< slot holding key, or -1
  std::int64_t insert(std::uint64_t key);      ///< slot for key (new if needed), -1 if full
  std::vector<int> states_;
  Eigen::VectorXd delta_;
  std::int64_t capacity_;
  int per_cell_;
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint8_t> used_;
  std::vector<int> count_;
  /// capacity x per_cell x k, left uninitialised: a slot's first count_ entries are written
  /// before they are read, and the untouched pages of a large table cost nothing.
  std::unique_ptr<double[]> reps_;
  std::int64_t cells_{0}, stored_{0};
};

}  // namespace scl::safety
