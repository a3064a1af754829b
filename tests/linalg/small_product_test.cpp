// lib/linalg/small_product.hpp: assign_product bitwise equal to Eigen's `dst.noalias() = lhs *
// rhs` on every shape up to 24, with plain, transposed and block operands.
#include <catch2/catch.hpp>

#include <random>

#include "bitwise.hpp"
#include "linalg/small_product.hpp"

using Eigen::Index;
using Eigen::MatrixXd;
using scl::linalg::detail::assign_product;

using scl::test::same_bits;
using scl::test::wide_random_matrix;

TEST_CASE("assign_product equals Eigen's product bitwise for every shape up to 24", "[linalg]") {
  std::mt19937_64 rng(26);
  Index mismatches = 0;
  for (Index rows = 1; rows <= 24; ++rows) {
    for (Index depth = 0; depth <= 24; ++depth) {
      for (Index cols = 1; cols <= 24; ++cols) {
        const int layout = static_cast<int>((rows + 3 * depth + 7 * cols) % 4);
        const MatrixXd a = layout & 1 ? wide_random_matrix(depth, rows, rng)
                                      : wide_random_matrix(rows, depth, rng);
        const MatrixXd b = layout & 2 ? wide_random_matrix(cols, depth, rng)
                                      : wide_random_matrix(depth, cols, rng);
        MatrixXd eigen(rows, cols), ours(rows, cols);
        auto check = [&](const auto& lhs, const auto& rhs) {
          eigen.noalias() = lhs * rhs;
          ours.setConstant(std::nan(""));
          assign_product(ours, lhs, rhs);
          if (!same_bits(eigen, ours)) {
            ++mismatches;
            UNSCOPED_INFO("rows " << rows << " depth " << depth << " cols " << cols << " layout "
                                  << layout);
          }
        };
        switch (layout) {
          case 0: check(a, b); break;
          case 1: check(a.transpose(), b); break;
          case 2: check(a, b.transpose()); break;
          default: check(a.transpose(), b.transpose()); break;
        }
      }
    }
  }
  CHECK(mismatches == 0);
}

TEST_CASE("assign_product on blocks of larger matrices equals Eigen's product", "[linalg]") {
  std::mt19937_64 rng(17);
  const MatrixXd big = wide_random_matrix(30, 30, rng);
  for (Index rows = 2; rows <= 14; ++rows) {
    for (Index depth = 1; depth <= 14; ++depth) {
      for (Index cols = 2; cols <= 14; ++cols) {
        MatrixXd eigen(rows, cols), ours(rows, cols);
        const auto lhs = big.block(1, 3, depth, rows).transpose();
        const auto rhs = big.block(5, 2, depth, cols);
        eigen.noalias() = lhs * rhs;
        assign_product(ours, lhs, rhs);
        CAPTURE(rows, depth, cols);
        CHECK(same_bits(eigen, ours));
      }
    }
  }
}
