#include "linalg/zoh.hpp"

#include <stdexcept>
#include <unsupported/Eigen/MatrixFunctions>

namespace scl::linalg {

Eigen::MatrixXd expm(const Eigen::MatrixXd& M) {
  if (M.rows() != M.cols()) throw std::invalid_argument("expm: matrix must be square");
  if (M.size() == 0) return M;
  return M.exp();
}

Discrete zoh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double dt) {
  const Eigen::Index n = A.rows();
  const Eigen::Index m = B.cols();
  if (A.cols() != n || B.rows() != n) throw std::invalid_argument("zoh: A must be n x n, B n x m");
  if (!(dt > 0.0)) throw std::invalid_argument("zoh: dt must be positive");
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n + m, n + m);
  M.topLeftCorner(n, n) = A * dt;
  M.topRightCorner(n, m) = B * dt;
  const Eigen::MatrixXd E = expm(M);
  return {E.topLeftCorner(n, n), E.topRightCorner(n, m)};
}

}  // namespace scl::linalg
