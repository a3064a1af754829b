#pragma once
// dst = lhs · rhs for small dynamic matrices (a few to a few tens of rows; the DARE solver's
// doubling), bitwise equal to Eigen's `dst.noalias() = lhs * rhs`, without the overhead that
// Eigen's general matrix-matrix path (GEMM) has at these sizes (zeroing, packing both operands,
// blocking sizes).
//
// Eigen 3.4 evaluates a dynamic product lazily (coefficient-based) when depth + rows + cols < 20
// and through GEMV when the result has one row or column; those cases are left to Eigen. Otherwise
// it runs GEMM, whose kernel (gebp) sums each dst(i, j) = Σ_k lhs(i, k) rhs(k, j) from 0 in k
// order with separate multiply and add, except in one micro kernel: with SSE2 doubles (packets of
// 2, micro panels of mr = 4 rows and nr = 4 columns) rows are taken in blocks of 4, then one
// block of 2, then one at a time, and for that block of 2 rows, in the columns that fall in
// blocks of 4, the first 8·⌊depth/8⌋ terms go alternately into two sums (even k, odd k) that are
// added before the remaining terms (GeneralBlockPanelKernel.h, lhs_process_one_packet). This
// reproduces that order. It is used only where those kernel parameters hold (checked at compile
// time: SSE2 packets of 2 doubles, mr = nr = 4, no FMA); elsewhere Eigen's product runs.
// tests/linalg/small_product_test.cpp compares the two bitwise over every shape up to 24.
#include <Eigen/Dense>

namespace scl::linalg::detail {

#if defined(__FMA__) || defined(EIGEN_VECTORIZE_FMA)
inline constexpr bool kGemmOrderKnown = false;
#else
inline constexpr bool kGemmOrderKnown =
    Eigen::internal::gebp_traits<double, double>::LhsProgress == 2 &&
    Eigen::internal::gebp_traits<double, double>::RhsProgress == 1 &&
    Eigen::internal::gebp_traits<double, double>::mr == 4 &&
    Eigen::internal::gebp_traits<double, double>::nr == 4;
#endif

/// Whether Eigen computes `dst.noalias() = lhs * rhs` (rows × depth times depth × cols) through
/// its GEMM kernel (else lazily or by GEMV).
inline bool eigen_uses_gemm(Eigen::Index rows, Eigen::Index depth, Eigen::Index cols) {
  if (depth + rows + cols < 20 && depth > 0) return false;  // coefficient-based (lazy)
  return rows > 1 && cols > 1 && depth > 0;                  // else zero result or GEMV
}

/// dst = lhs · rhs, bitwise as `dst.noalias() = lhs * rhs` (dst must not alias lhs or rhs; it is
/// resized by Eigen's path only, so it must already have the product's size). Does not allocate.
template <typename Lhs, typename Rhs>
void assign_product(Eigen::MatrixXd& dst, const Eigen::MatrixBase<Lhs>& lhs,
                    const Eigen::MatrixBase<Rhs>& rhs) {
  const Eigen::Index rows = lhs.rows(), depth = lhs.cols(), cols = rhs.cols();
  if (!kGemmOrderKnown || !eigen_uses_gemm(rows, depth, cols)) {
    dst.noalias() = lhs * rhs;
    return;
  }
  const auto& a = lhs.derived();
  const auto& b = rhs.derived();
  const Eigen::Index rows4 = (rows / 4) * 4;                   // blocks of 4 rows
  const Eigen::Index rows2 = rows4 + ((rows - rows4) / 2) * 2;  // [rows4, rows2): a block of 2
  const Eigen::Index cols4 = (cols / 4) * 4;                   // blocks of 4 columns
  const Eigen::Index depth8 = depth & ~Eigen::Index{7};
  // Blocks of 4 columns: 4 × 4 register blocks, each sum from 0 in k order.
  for (Eigen::Index j = 0; j < cols4; j += 4) {
    for (Eigen::Index i = 0; i < rows4; i += 4) {
      double c[4][4] = {};  // c[column][row]
      for (Eigen::Index k = 0; k < depth; ++k) {
        double ak[4], bk[4];
        for (int r = 0; r < 4; ++r) ak[r] = a.coeff(i + r, k);
        for (int q = 0; q < 4; ++q) bk[q] = b.coeff(k, j + q);
        for (int q = 0; q < 4; ++q)
          for (int r = 0; r < 4; ++r) c[q][r] += ak[r] * bk[q];
      }
      for (int q = 0; q < 4; ++q)
        for (int r = 0; r < 4; ++r) dst.coeffRef(i + r, j + q) = c[q][r];
    }
    if (rows2 > rows4) {  // the block of 2 rows: even and odd k apart over the first depth8 terms
      double c[4][2] = {}, d[4][2] = {};
      for (Eigen::Index k = 0; k < depth8; k += 2) {
        for (int q = 0; q < 4; ++q) {
          const double b0 = b.coeff(k, j + q), b1 = b.coeff(k + 1, j + q);
          for (int r = 0; r < 2; ++r) {
            c[q][r] += a.coeff(rows4 + r, k) * b0;
            d[q][r] += a.coeff(rows4 + r, k + 1) * b1;
          }
        }
      }
      for (int q = 0; q < 4; ++q)
        for (int r = 0; r < 2; ++r) c[q][r] = c[q][r] + d[q][r];
      for (Eigen::Index k = depth8; k < depth; ++k)
        for (int q = 0; q < 4; ++q) {
          const double bk = b.coeff(k, j + q);
          for (int r = 0; r < 2; ++r) c[q][r] += a.coeff(rows4 + r, k) * bk;
        }
      for (int q = 0; q < 4; ++q)
        for (int r = 0; r < 2; ++r) dst.coeffRef(rows4 + r, j + q) = c[q][r];
    }
    for (Eigen::Index i = rows2; i < rows; ++i) {  // the last row
      double c[4] = {};
      for (Eigen::Index k = 0; k < depth; ++k) {
        const double ak = a.coeff(i, k);
        for (int q = 0; q < 4; ++q) c[q] += ak * b.coeff(k, j + q);
      }
      for (int q = 0; q < 4; ++q) dst.coeffRef(i, j + q) = c[q];
    }
  }
  // The remaining columns one at a time: every sum sequential.
  for (Eigen::Index j = cols4; j < cols; ++j) {
    Eigen::Index i = 0;
    for (; i < rows4; i += 4) {
      double c[4] = {};
      for (Eigen::Index k = 0; k < depth; ++k) {
        const double bk = b.coeff(k, j);
        for (int r = 0; r < 4; ++r) c[r] += a.coeff(i + r, k) * bk;
      }
      for (int r = 0; r < 4; ++r) dst.coeffRef(i + r, j) = c[r];
    }
    for (; i < rows; ++i) {
      double c = 0.0;
      for (Eigen::Index k = 0; k < depth; ++k) c += a.coeff(i, k) * b.coeff(k, j);
      dst.coeffRef(i, j) = c;
    }
  }
}

}  // namespace scl::linalg::detail
