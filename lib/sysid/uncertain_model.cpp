#include "sysid/uncertain_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace scl::sysid {
namespace {

void check_size(const char* name, const Eigen::MatrixXd& truth, const Eigen::MatrixXd& estimate,
                const Eigen::MatrixXd& bound) {
  if (truth.rows() != estimate.rows() || truth.cols() != estimate.cols() ||
      bound.rows() != estimate.rows() || bound.cols() != estimate.cols()) {
    throw std::invalid_argument(std::string("coverage: true ") + name + ": expected " +
                                std::to_string(estimate.rows()) + "x" +
                                std::to_string(estimate.cols()) + ", got " +
                                std::to_string(truth.rows()) + "x" + std::to_string(truth.cols()));
  }
}

Eigen::Index count_covered(const Eigen::MatrixXd& truth, const Eigen::MatrixXd& estimate,
                           const Eigen::MatrixXd& bound, double tolerance) {
  Eigen::Index covered = 0;
  for (Eigen::Index j = 0; j < truth.cols(); ++j) {
    for (Eigen::Index i = 0; i < truth.rows(); ++i) {
      const double slack = tolerance * std::max(1.0, std::abs(truth(i, j)));
      if (std::abs(truth(i, j) - estimate(i, j)) <= bound(i, j) + slack) ++covered;
    }
  }
  return covered;
}

}  // namespace

double coverage(const UncertainModel& m, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                const Eigen::MatrixXd& F, double tolerance) {
  if (!m.valid) return std::numeric_limits<double>::quiet_NaN();
  check_size("A", A, m.A, m.dA);
  check_size("B", B, m.B, m.dB);
  check_size("F", F, m.F, m.dF);
  const Eigen::Index total = A.size() + B.size() + F.size();
  if (total == 0) return std::numeric_limits<double>::quiet_NaN();
  const Eigen::Index covered = count_covered(A, m.A, m.dA, tolerance) +
                               count_covered(B, m.B, m.dB, tolerance) +
                               count_covered(F, m.F, m.dF, tolerance);
  return static_cast<double>(covered) / static_cast<double>(total);
}

}  // namespace scl::sysid
