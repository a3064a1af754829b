#include "linalg/dare.hpp"

#include <cmath>

#include "linalg/eig.hpp"
#include "linalg/small_product.hpp"

namespace scl::linalg {

double dare_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& R, const Eigen::MatrixXd& X) {
  const Eigen::MatrixXd BtXA = B.transpose() * X * A;
  const Eigen::MatrixXd S = R + B.transpose() * X * B;
  const Eigen::MatrixXd res =
      A.transpose() * X * A - BtXA.transpose() * S.ldlt().solve(BtXA) + Q - X;
  return res.norm() / std::max(1.0, X.norm());
}

DareResult solve_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                      const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                      const DareOptions& options) {
  DareSolver solver(A.rows(), B.cols());
  return solver.solve(A, B, Q, R, options);
}

DareSolver::DareSolver(Eigen::Index n, Eigen::Index m)
    : n_(n),
      m_(m),
      I_(Eigen::MatrixXd::Identity(n, n)),
      RinvBt_(m, n),
      Ak_(n, n),
      Gk_(n, n),
      Hk_(n, n),
      W_in_(n, n),
      WinvA_(n, n),
      WinvG_(n, n),
      AtH_(n, n),
      AWinvG_(n, n),
      H_next_(n, n),
      G_next_(n, n),
      A_next_(n, n),
      BtX_(m, n),
      BtXA_(m, n),
      S_(m, m),
      AtX_(n, n),
      AtXA_(n, n),
      BtXA_K_(n, n),
      res_(n, n),
      A_cl_(n, n),
      R_llt_(m),
      W_(n),
      S_ldlt_(m),
      radius_(n) {
  out_.X.resize(n, n);
  out_.K.resize(m, n);
}

// Every step below is the one of the plain formulation (kept in the comments) with its
// temporaries named: Eigen evaluates a nested product's inner factor into a plain matrix, and
// `X = Y + P * Q` as X = Y; X += P Q, which is what `.noalias() = Y + P * Q` does into X, so the
// kernels and their order are unchanged. Operands and destinations stay full (heap) matrices of
// the same shapes as those temporaries.
const DareResult& DareSolver::solve(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                    const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                    const DareOptions& options) {
  DareResult& out = out_;
  out.status = DareStatus::kBadInput;
  out.residual = 0.0;
  out.closed_loop_radius = 0.0;
  out.iterations = 0;
  out.message.clear();
  // A failure before X exists leaves X and K empty, as a fresh DareResult (callers test X.size()).
  const auto fail = [&out](DareStatus status, const char* message) -> const DareResult& {
    out.status = status;
    out.message = message;
    out.X.resize(0, 0);
    out.K.resize(0, 0);
    return out;
  };
  const Eigen::Index n = n_;
  const Eigen::Index m = m_;
  if (A.rows() != n || A.cols() != n || B.rows() != n || B.cols() != m || Q.rows() != n ||
      Q.cols() != n || R.rows() != m || R.cols() != m)
    return fail(DareStatus::kBadInput,
                "inconsistent sizes: need A n x n, B n x m, Q n x n, R m x m");
  if (!A.allFinite() || !B.allFinite() || !Q.allFinite() || !R.allFinite())
    return fail(DareStatus::kBadInput, "non-finite entries in A, B, Q or R");
  if ((R - R.transpose()).norm() > 1e-12 * std::max(1.0, R.norm()) ||
      (Q - Q.transpose()).norm() > 1e-12 * std::max(1.0, Q.norm()))
    return fail(DareStatus::kBadInput, "Q and R must be symmetric");
  R_llt_.compute(R);
  if (R_llt_.info() != Eigen::Success) return fail(DareStatus::kBadInput, "R is not positive definite");

  Ak_ = A;
  RinvBt_ = R_llt_.solve(B.transpose());  // G_0 = B R⁻¹ Bᵀ
  Gk_.noalias() = B * RinvBt_;
  Gk_ = 0.5 * (Gk_ + Gk_.transpose());
  Hk_ = Q;
  bool converged = false;
  for (int it = 0; it < options.max_iterations; ++it) {
    out.iterations = it + 1;
    // The products by detail::assign_product (bitwise Eigen's; dst = A + B C is Eigen's dst = A,
    // then dst += B C, i.e. fl(A + fl(B C)) per entry, as the sums below).
    detail::assign_product(W_in_, Gk_, Hk_);
    W_in_ += I_;  // W = I + G_k H_k
    W_.compute(W_in_);
    WinvA_ = W_.solve(Ak_);  // W⁻¹ A_k
    WinvG_ = W_.solve(Gk_);  // W⁻¹ G_k
    detail::assign_product(AtH_, Ak_.transpose(), Hk_);
    detail::assign_product(H_next_, AtH_, WinvA_);
    H_next_ += Hk_;  // H_k + A_kᵀ H_k W⁻¹ A_k
    detail::assign_product(AWinvG_, Ak_, WinvG_);
    detail::assign_product(G_next_, AWinvG_, Ak_.transpose());
    G_next_ += Gk_;  // G_k + A_k W⁻¹ G_k A_kᵀ
    detail::assign_product(A_next_, Ak_, WinvA_);
    // In place as the plain formulation wrote them (the same reads and writes).
    H_next_ = 0.5 * (H_next_ + H_next_.transpose());
    G_next_ = 0.5 * (G_next_ + G_next_.transpose());
    if (!H_next_.allFinite() || !G_next_.allFinite() || !A_next_.allFinite())
      return fail(DareStatus::kNotStabilising,
                  "doubling diverged (no stabilising solution: (A, B) not stabilisable?)");
    const double change = (H_next_ - Hk_).norm() / std::max(1.0, H_next_.norm());
    Hk_.swap(H_next_);
    Gk_.swap(G_next_);
    Ak_.swap(A_next_);
    if (change <= options.tolerance) {
      converged = true;
      break;
    }
  }
  out.X = Hk_;
  // S = R + BᵀXB and K = S⁻¹ BᵀXA; dare_residual(A, B, Q, R, X) recomputes BᵀX A, S and its
  // solve of BᵀXA (= K): the same values, taken from here.
  BtX_.noalias() = B.transpose() * Hk_;
  S_.noalias() = R + BtX_ * B;
  BtXA_.noalias() = BtX_ * A;
  S_ldlt_.compute(S_);
  out.K = S_ldlt_.solve(BtXA_);
  AtX_.noalias() = A.transpose() * Hk_;
  AtXA_.noalias() = AtX_ * A;
  BtXA_K_.noalias() = BtXA_.transpose() * out.K;
  res_ = AtXA_ - BtXA_K_ + Q - Hk_;  // AᵀXA − (BᵀXA)ᵀ S⁻¹ BᵀXA + Q − X
  out.residual = res_.norm() / std::max(1.0, Hk_.norm());
  A_cl_.noalias() = A - B * out.K;
  out.closed_loop_radius = radius_(A_cl_);
  if (!converged) {
    out.status = DareStatus::kNotConverged;
    out.message = "doubling did not converge in " + std::to_string(options.max_iterations) +
                  " iterations";
  } else if (!(out.closed_loop_radius < 1.0)) {
    out.status = DareStatus::kNotStabilising;
    out.message = "solution is not stabilising: rho(A - BK) = " +
                  std::to_string(out.closed_loop_radius);
  } else if (!(out.residual <= options.residual_tolerance)) {
    out.status = DareStatus::kNotConverged;
    out.message = "residual " + std::to_string(out.residual) + " above tolerance";
  } else {
    out.status = DareStatus::kOk;
  }
  return out;
}

}  // namespace scl::linalg
