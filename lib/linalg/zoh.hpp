#pragma once
// Zero-order-hold discretisation by the block matrix exponential (SPEC §2):
//   expm([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]].
#include <Eigen/Dense>

namespace scl::linalg {

/// Matrix exponential (Padé approximant with scaling and squaring, Eigen's implementation).
Eigen::MatrixXd expm(const Eigen::MatrixXd& M);

struct Discrete {
  Eigen::MatrixXd A;
  Eigen::MatrixXd B;
};

/// Exact ZOH discretisation of x' = A x + B u with step dt.
/// @throws std::invalid_argument on inconsistent sizes or dt <= 0.
Discrete zoh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double dt);

}  // namespace scl::linalg
