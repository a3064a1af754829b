#pragma once
// Helpers of the tests that compare two computations bit for bit (tests/linalg, tests/sysid).
#include <Eigen/Dense>

#include <cmath>
#include <cstddef>
#include <cstring>
#include <random>

namespace scl::test {

/// N(0, 1) entries times exp(3 N(0, 1)): magnitudes over several decades, so that the rounding
/// depends on the summation order.
inline Eigen::MatrixXd wide_random_matrix(Eigen::Index rows, Eigen::Index cols,
                                          std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m(i) = normal(rng) * std::exp(3.0 * normal(rng));
  return m;
}

/// Same shape and the same bytes (an empty matrix's data is never passed to memcmp).
inline bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 || std::memcmp(a.data(), b.data(),
                                       sizeof(double) * static_cast<std::size_t>(a.size())) == 0);
}

}  // namespace scl::test
