#pragma once
#include <Eigen/Dense>

namespace scl::linalg {

/// Eigenvalues of a real square matrix.
Eigen::VectorXcd eigenvalues(const Eigen::MatrixXd& A);

/// max |λ_i(A)|; +inf if A contains non-finite entries.
double spectral_radius(const Eigen::MatrixXd& A);

/// spectral_radius for n x n matrices with the eigensolver's workspace sized once: a call does
/// not allocate (the stage runner computes one per kernel update). Same results as
/// spectral_radius.
class SpectralRadius {
 public:
  explicit SpectralRadius(Eigen::Index n) : es_(n), n_(n) {}
  /// @throws std::invalid_argument unless A is n x n.
  double operator()(const Eigen::Ref<const Eigen::MatrixXd>& A);

 private:
  Eigen::EigenSolver<Eigen::MatrixXd> es_;
  Eigen::Index n_;
};

}  // namespace scl::linalg
