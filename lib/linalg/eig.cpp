#include "linalg/eig.hpp"

#include <limits>
#include <stdexcept>

namespace scl::linalg {

Eigen::VectorXcd eigenvalues(const Eigen::MatrixXd& A) {
  if (A.size() == 0) return Eigen::VectorXcd();
  Eigen::EigenSolver<Eigen::MatrixXd> es(A, /*computeEigenvectors=*/false);
  return es.eigenvalues();
}

double spectral_radius(const Eigen::MatrixXd& A) {
  if (A.size() == 0) return 0.0;
  if (A.rows() != A.cols()) throw std::invalid_argument("spectral_radius: matrix is not square");
  return SpectralRadius(A.rows())(A);
}

double SpectralRadius::operator()(const Eigen::Ref<const Eigen::MatrixXd>& A) {
  if (A.rows() != n_ || A.cols() != n_)
    throw std::invalid_argument("SpectralRadius: matrix of the wrong size");
  if (A.size() == 0) return 0.0;
  if (!A.allFinite()) return std::numeric_limits<double>::infinity();
  es_.compute(A, /*computeEigenvectors=*/false);
  if (es_.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return es_.eigenvalues().cwiseAbs().maxCoeff();
}

}  // namespace scl::linalg
