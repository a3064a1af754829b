// detail::upper_triangular_inverse (Regression's solve): bitwise equal to the column-by-column
// back substitution it replaces.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "bitwise.hpp"
#include "sysid/regression.hpp"

using Eigen::Index;
using Eigen::MatrixXd;

using scl::test::same_bits;
using scl::test::wide_random_matrix;

TEST_CASE("upper_triangular_inverse equals column-by-column back substitution", "[sysid]") {
  std::mt19937_64 rng(5);
  for (Index q = 1; q <= 24; ++q) {
    for (int trial = 0; trial < 5; ++trial) {
      MatrixXd t = wide_random_matrix(q, q, rng).triangularView<Eigen::Upper>();
      for (Index j = 0; j < q; ++j) t(j, j) = std::abs(t(j, j)) + 1e-3;
      MatrixXd reference = MatrixXd::Zero(q, q);  // the loop order the function had before
      for (Index j = 0; j < q; ++j) {
        reference(j, j) = 1.0 / t(j, j);
        for (Index k = 0; k < j; ++k) {  // i = j − 1 down to 0
          const Index i = j - 1 - k;
          double sum = 0.0;
          for (Index l = i + 1; l <= j; ++l) sum += t(i, l) * reference(l, j);
          reference(i, j) = -sum / t(i, i);
        }
      }
      MatrixXd inverse(q, q);
      scl::sysid::detail::upper_triangular_inverse(t, inverse);
      CAPTURE(q, trial);
      CHECK(same_bits(reference, inverse));
    }
  }
}
