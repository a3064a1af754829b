#pragma once
// Internal to lib/sysid: one multi-output least-squares problem y = Θᵀ φ (φ ∈ R^q, y ∈ R^r, the
// same regressor for every output) over a window of samples, kept as O(1)-per-sample statistics
// in one of two forms:
//
//  - kSquareRoot: the upper-triangular factor T ((q+r)×(q+r)) of the stacked rows [φᵀ yᵀ],
//    i.e. TᵀT = Σ w [φ; y][φ; y]ᵀ, updated by Givens rotations (Golub & Van Loan §6.5.3; the
//    square-root information filter). With T = [T11 T12; 0 T22], Θ = T11⁻¹ T12, the residual sum
//    of squares of output i is ‖T22(:, i)‖² and (ΦᵀWΦ)⁻¹ = T11⁻¹T11⁻ᵀ. This is batch Householder
//    QR done one row at a time: the condition number is not squared and the noise-free residual
//    is exact (no cancellation). Exponential forgetting multiplies T by √λ_f before each row.
//    It cannot remove a row.
//  - kGram: the sums G = Σ φφᵀ, Y = Σ φyᵀ, s = Σ y∘y, which can remove a row by subtraction
//    (sliding window). Solved by Cholesky of the Jacobi-equilibrated G̃ = D⁻¹GD⁻¹; accurate to
//    about κ(G̃)·ε, and RSS = s − ‖T11⁻ᵀY‖² cancels to ~ε·s for noise-free data (clamped at 0).
//    Subtraction leaves rounding of the order ε·M_j in column j, M_j = Σ φ_j² over every row
//    added or removed since the statistics were last exact; relative to G_jj that is ε/ρ_j with
//    ρ_j = G_jj / M_j. The reported reciprocal condition is therefore rcond(G̃)·min_j ρ_j: without
//    the factor, a column whose window energy is pure cancellation residue (an input that has
//    been zero for a whole window) would be equilibrated to a unit column and look regular.
//
// Both feed the same solve: Θ, the per-output residual variance σ_i² = RSS_i / max(1, N − q) and
// the parameter standard deviations σ_i·sqrt((G⁻¹)_jj) (SPEC §5: covariance σ̂_i² ⊗ (ΦᵀΦ)⁻¹).
// Everything is sized at construction; nothing allocates afterwards.
#include <Eigen/Dense>

namespace scl::sysid::detail {

class Regression {
 public:
  enum class Form { kSquareRoot, kGram };

  /// q regressors, r outputs. q >= 1, r >= 1.
  Regression(Eigen::Index q, Eigen::Index r, Form form);

  void reset();
  /// Multiplies every past sample's weight by `factor` (exponential forgetting).
  void scale(double factor);
  /// Adds the sample row = [φ; y] (size q + r) with weight 1.
  void add(const Eigen::Ref<const Eigen::VectorXd>& row);
  /// Removes a sample added before (kGram only).
  void remove(const Eigen::Ref<const Eigen::VectorXd>& row);
  /// Takes over the statistics of `other` (same sizes and form).
  void assign_from(const Regression& other);

  /// Solves with `count` the (effective) number of samples. Returns false, leaving theta_t() and
  /// stddev() as they were, if the equilibrated Gram matrix is singular or its reciprocal
  /// condition estimate is below `min_rcond`.
  bool solve(double count, double min_rcond);

  /// r×q: row i is θ_iᵀ.
  const Eigen::MatrixXd& theta_t() const { return theta_t_; }
  /// r×q: standard deviation of each entry of theta_t().
  const Eigen::MatrixXd& stddev() const { return stddev_; }
  /// Reciprocal condition estimate of the equilibrated Gram matrix at the last solve attempt:
  /// 1 / κ₁(T11 D⁻¹)², D = diag of T11's column norms (kGram: times min_j ρ_j); 0 if singular.
  double rcond() const { return rcond_; }
  Eigen::Index regressors() const { return q_; }
  Eigen::Index outputs() const { return r_; }

 private:
  bool solve_small(double count, double min_rcond);  // kSquareRoot, q <= 2, r <= 2
  bool factor_gram();                 // kGram: T11 from G, false if not positive definite
  bool invert_t11(double min_rcond);  // rinv_ = T11⁻¹ and rcond_; false if too ill-conditioned

  Eigen::Index q_, r_;
  Form form_;
  // kSquareRoot statistics
  Eigen::MatrixXd T_;
  Eigen::VectorXd v_;  // row being rotated in
  // kGram statistics
  Eigen::MatrixXd G_, Y_;
  Eigen::VectorXd s_, gross_;  // gross_: M_j, Σ φ_j² over rows added or removed
  // solve workspace
  Eigen::MatrixXd t11_, t12_, rinv_, theta_new_;
  Eigen::VectorXd colnorm_, rss_, ginv_diag_;
  // results
  Eigen::MatrixXd theta_t_, stddev_;
  double rcond_{0.0};
};

/// Tinv = T⁻¹ for upper-triangular T (q×q, nonzero diagonal) by back substitution (bitwise the
/// column-by-column order, computed row by row); Tinv must be q×q. Does not allocate.
void upper_triangular_inverse(const Eigen::MatrixXd& T, Eigen::MatrixXd& Tinv);

}  // namespace scl::sysid::detail
