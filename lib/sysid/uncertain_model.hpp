#pragma once
// Interval model identified online (SPEC §5, thesis §6.3.1): estimates of the plant
// x+ = A x + B u and the reference generator r+ = F r, each entry with a half-width bound
// (dA, dB, dF >= 0), so the true entry is taken to lie in [Â − dA, Â + dA] (thesis §8.4.2).
#include <Eigen/Dense>
#include <cstdint>

namespace scl::sysid {

/// Interval model of x+ = A x + B u, r+ = F r: estimates and half-width bounds (>= 0).
struct UncertainModel {
  Eigen::MatrixXd A, B, F, dA, dB, dF;
  bool valid{false};        ///< false until both regressions have been solved once
  std::int64_t samples{0};  ///< accepted samples since construction or reset()
  /// Zeroes every entry and bound (sizes kept) and marks the model invalid with no samples.
  void clear() {
    A.setZero();
    B.setZero();
    F.setZero();
    dA.setZero();
    dB.setZero();
    dF.setZero();
    valid = false;
    samples = 0;
  }
};

/// Fraction of the entries of (A, B, F) with |true − estimate| <= bound + tolerance·max(1, |true|).
/// NaN if !model.valid. `tolerance` (default 0: the literal definition) is an allowance for
/// rounding: with noise-free data the bounds are themselves rounding-level (~1e-16 relative) and
/// whether an entry counts as covered is then a matter of the last bits; pass e.g. 1e-9 there.
/// @throws std::invalid_argument if the true matrices' sizes differ from the model's.
double coverage(const UncertainModel& m, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                const Eigen::MatrixXd& F, double tolerance = 0.0);

}  // namespace scl::sysid
