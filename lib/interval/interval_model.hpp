#pragma once
// Uncertain discrete LTI model in midpoint-radius form (SPEC §6: T̃ = T̂ ± ΔT, B̃1 = B̂1 ± ΔB1).
#include <Eigen/Core>

namespace scl::interval {

/// X+ = T X + B u with T ∈ [Tc − Tr, Tc + Tr], B ∈ [Bc − Br, Bc + Br] elementwise (Tr, Br >= 0).
/// Tc, Tr: nx x nx; Bc, Br: nx x m. Every true model inside the bounds is covered, including a
/// different one at every step.
struct IntervalModel {
  Eigen::MatrixXd Tc, Tr, Bc, Br;
  Eigen::Index nx() const { return Tc.rows(); }
  Eigen::Index m() const { return Bc.cols(); }
};

}  // namespace scl::interval
