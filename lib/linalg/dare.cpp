#include "linalg/dare.hpp"

#include <cmath>

#include "linalg/eig.hpp"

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
  DareResult out;
  const Eigen::Index n = A.rows();
  const Eigen::Index m = B.cols();
  if (A.cols() != n || B.rows() != n || Q.rows() != n || Q.cols() != n || R.rows() != m ||
      R.cols() != m) {
    out.message = "inconsistent sizes: need A n x n, B n x m, Q n x n, R m x m";
    return out;
  }
  if (!A.allFinite() || !B.allFinite() || !Q.allFinite() || !R.allFinite()) {
    out.message = "non-finite entries in A, B, Q or R";
    return out;
  }
  if ((R - R.transpose()).norm() > 1e-12 * std::max(1.0, R.norm()) ||
      (Q - Q.transpose()).norm() > 1e-12 * std::max(1.0, Q.norm())) {
    out.message = "Q and R must be symmetric";
    return out;
  }
  Eigen::LLT<Eigen::MatrixXd> R_llt(R);
  if (R_llt.info() != Eigen::Success) {
    out.message = "R is not positive definite";
    return out;
  }

  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd Ak = A;
  Eigen::MatrixXd Gk = B * R_llt.solve(B.transpose());
  Gk = 0.5 * (Gk + Gk.transpose());
  Eigen::MatrixXd Hk = Q;
  bool converged = false;
  for (int it = 0; it < options.max_iterations; ++it) {
    out.iterations = it + 1;
    Eigen::PartialPivLU<Eigen::MatrixXd> W(I + Gk * Hk);
    const Eigen::MatrixXd WinvA = W.solve(Ak);                 // W⁻¹ A_k
    const Eigen::MatrixXd WinvG = W.solve(Gk);                 // W⁻¹ G_k
    Eigen::MatrixXd H_next = Hk + Ak.transpose() * Hk * WinvA;
    Eigen::MatrixXd G_next = Gk + Ak * WinvG * Ak.transpose();
    Eigen::MatrixXd A_next = Ak * WinvA;
    H_next = 0.5 * (H_next + H_next.transpose());
    G_next = 0.5 * (G_next + G_next.transpose());
    if (!H_next.allFinite() || !G_next.allFinite() || !A_next.allFinite()) {
      out.status = DareStatus::kNotStabilising;
      out.message = "doubling diverged (no stabilising solution: (A, B) not stabilisable?)";
      return out;
    }
    const double change = (H_next - Hk).norm() / std::max(1.0, H_next.norm());
    Hk = std::move(H_next);
    Gk = std::move(G_next);
    Ak = std::move(A_next);
    if (change <= options.tolerance) {
      converged = true;
      break;
    }
  }
  out.X = Hk;
  const Eigen::MatrixXd S = R + B.transpose() * Hk * B;
  out.K = S.ldlt().solve(B.transpose() * Hk * A);
  out.residual = dare_residual(A, B, Q, R, Hk);
  out.closed_loop_radius = spectral_radius(A - B * out.K);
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
