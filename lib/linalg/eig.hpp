#pragma once
#include <Eigen/Dense>

namespace scl::linalg {

/// Eigenvalues of a real square matrix.
Eigen::VectorXcd eigenvalues(const Eigen::MatrixXd& A);

/// max |λ_i(A)|; +inf if A contains non-finite entries.
double spectral_radius(const Eigen::MatrixXd& A);

}  // namespace scl::linalg
