#pragma once
// Discrete-time algebraic Riccati equation
//   X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q
// solved by the structured doubling algorithm (SDA; Chu, Fan, Lin 2005): with
// A_0 = A, G_0 = B R⁻¹ Bᵀ, H_0 = Q and W_k = I + G_k H_k,
//   A_{k+1} = A_k W_k⁻¹ A_k,  G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,  H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k,
// H_k converges quadratically to the stabilising solution when (A, B) is stabilisable and
// (A, Q) has no unobservable modes on the unit circle. The result is checked by its residual
// and by the spectral radius of A − BK.
#include <Eigen/Dense>
#include <string>

#include "linalg/eig.hpp"

namespace scl::linalg {

enum class DareStatus { kOk, kNotConverged, kNotStabilising, kBadInput };

struct DareResult {
  DareStatus status{DareStatus::kBadInput};
  Eigen::MatrixXd X;        ///< stabilising solution
  Eigen::MatrixXd K;        ///< (R + BᵀXB)⁻¹ BᵀXA
  double residual{0.0};     ///< ‖Riccati residual‖_F / max(1, ‖X‖_F)
  double closed_loop_radius{0.0};  ///< ρ(A − BK)
  int iterations{0};
  std::string message;      ///< why the status is not kOk
  bool ok() const { return status == DareStatus::kOk; }
};

struct DareOptions {
  int max_iterations{100};
  double tolerance{1e-13};           ///< relative change of H_k that ends the doubling
  double residual_tolerance{1e-8};   ///< accepted relative residual
};

/// Solves the DARE. Never throws for numerical trouble; the status says what happened.
/// R must be symmetric positive definite (checked), Q symmetric.
DareResult solve_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                      const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                      const DareOptions& options = {});

/// solve_dare for one size (A n x n, B n x m) with every matrix and decomposition of the doubling
/// sized once, for a caller that solves many DAREs of that size (the safety filter's model gain,
/// a new identified model every few steps): a solve that ends kOk does not allocate. The same
/// operations in the same order as solve_dare, which is this with a fresh workspace, so the
/// results are bit for bit solve_dare's.
class DareSolver {
 public:
  DareSolver(Eigen::Index n, Eigen::Index m);
  /// solve_dare(A, B, Q, R, options); the result lives until the next solve. Other sizes than
  /// the workspace's are kBadInput.
  const DareResult& solve(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                          const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                          const DareOptions& options = {});

 private:
  Eigen::Index n_, m_;
  DareResult out_;
  Eigen::MatrixXd I_;
  Eigen::MatrixXd RinvBt_;                  // m x n: R⁻¹ Bᵀ
  Eigen::MatrixXd Ak_, Gk_, Hk_;            // the doubling's iterates
  Eigen::MatrixXd W_in_, WinvA_, WinvG_;    // I + G_k H_k, W⁻¹ A_k, W⁻¹ G_k
  Eigen::MatrixXd AtH_, AWinvG_;            // A_kᵀ H_k, A_k W⁻¹ G_k
  Eigen::MatrixXd H_next_, G_next_, A_next_;
  Eigen::MatrixXd BtX_, BtXA_, S_;          // m x n, m x n, m x m
  Eigen::MatrixXd AtX_, AtXA_, BtXA_K_, res_, A_cl_;  // the residual and the closed loop
  Eigen::LLT<Eigen::MatrixXd> R_llt_;
  Eigen::PartialPivLU<Eigen::MatrixXd> W_;
  Eigen::LDLT<Eigen::MatrixXd> S_ldlt_;
  SpectralRadius radius_;
};

/// Relative Frobenius residual of the DARE at X.
double dare_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& R, const Eigen::MatrixXd& X);

}  // namespace scl::linalg
