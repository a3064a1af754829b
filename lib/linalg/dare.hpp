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

/// Relative Frobenius residual of the DARE at X.
double dare_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                     const Eigen::MatrixXd& R, const Eigen::MatrixXd& X);

}  // namespace scl::linalg
