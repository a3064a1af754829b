#pragma once
// Online least-squares identification with parametric uncertainty (SPEC §5; thesis §6.3.1,
// §8.4.2). Plant rows x_{k+1,i} = θ_iᵀ φ_k with φ_k = [x_k; u_k] (all plant inputs) and θ_iᵀ row i
// of [A B]; reference rows r_{k+1,i} = f_iᵀ r_k. With G = ΦᵀWΦ, per output
//   Θ = G⁻¹ ΦᵀW X₊,   σ̂_i² = RSS_i / max(1, N − q),   std(θ_ij) = σ̂_i · sqrt((G⁻¹)_jj),
// W the sample weights and N = Σ w. The half-width bound is √3·std (uniform) or λ·std (normal).
// The authors' normal option multiplies the variance (λ·σ²), a unit bug that is not copied.
//
// O(1) work per sample in k (sizes q = n + m, p fixed):
//  - growing and forgetting windows: the triangular factor of the stacked rows [φᵀ x₊ᵀ] is
//    updated by Givens rotations (square-root information form; forgetting scales it by √λ_f
//    first). It equals the R factor of a batch Householder QR, so the estimate never goes through
//    the normal equations.
//  - sliding window: running sums G, Y, s with a ring buffer of the last window_length samples;
//    the outgoing sample is subtracted. A second set of sums restarted every window_length
//    samples then holds exactly the current window and replaces the running sums, so rounding
//    from the subtractions never accumulates over more than 2·window_length updates. Solved by
//    Cholesky of the equilibrated G (normal-equation accuracy, κ(G̃)·ε). The residue of the
//    subtractions is counted in the condition estimate (regression.hpp), so a window whose data
//    are much smaller than the samples just removed is rejected rather than solved from noise.
// The estimate is recomputed after every sample once first_estimate_after() samples were seen
// (O(q³), independent of k).
#include <Eigen/Dense>
#include <cstdint>
#include <optional>
#include <string>

#include "sysid/identifier.hpp"
#include "sysid/regression.hpp"
#include "sysid/uncertain_model.hpp"

namespace scl::sysid {

enum class Window { kGrowing, kSliding, kForgetting };
/// Half-width √3·σ (uniform) or λ·σ (normal; NOT λ·σ², the authors' unit bug).
enum class BoundType { kUniform, kNormal };
/// Least squares on the measured regressor, or the instrumental-variable estimator of
/// instrumental_identifier.hpp (consistent under white measurement noise; growing window only).
enum class Estimator { kLeastSquares, kInstrumental };

struct IdentifierOptions {
  Estimator estimator{Estimator::kLeastSquares};
  Window window{Window::kGrowing};
  int window_length{1000};   ///< samples, sliding window
  double forgetting{0.995};  ///< λ_f in (0, 1], exponential forgetting
  /// First estimate after ceil(sample_factor·(p² + n(n+m))) samples (thesis uses 9).
  double sample_factor{9.0};
  BoundType bound{BoundType::kUniform};
  double lambda{3.0};  ///< normal bound multiplier
  /// A solve whose equilibrated Gram matrix has a reciprocal condition estimate below this is
  /// rejected (the previous estimate is kept).
  double min_rcond{1e-13};
  /// After the first estimate, re-solve every this many samples (1: every sample, as the
  /// authors' code; the sufficient statistics are updated every sample either way).
  int update_every{1};

  /// False, with the field, value and rule in `why` (if given), for an invalid option.
  bool is_valid(std::string* why = nullptr) const;
};

namespace detail {
/// ceil(sample_factor · (p² + n(n+m))), a product within rounding of an integer not rounded up.
std::int64_t first_estimate_count(double sample_factor, Eigen::Index n, Eigen::Index m,
                                  Eigen::Index p);
}  // namespace detail

/// √3 (uniform) or λ (normal): half-width = multiplier · parameter standard deviation.
double bound_multiplier(const IdentifierOptions& options);

class LeastSquaresIdentifier final : public Identifier {
 public:
  /// n states, m inputs, p reference states (p = 0: no reference; F is 0×0).
  /// @throws std::invalid_argument for invalid options, n < 1, m < 0, p < 0, or a sliding window
  ///   not longer than the number of regressors (n + m, p).
  LeastSquaresIdentifier(const IdentifierOptions& options, Eigen::Index n, Eigen::Index m,
                         Eigen::Index p);

  /// Records (x_k, u_k) -> x_{k+1} and r_k -> r_{k+1}. Updates the estimate (every step once
  /// enough samples). Returns true if model() is valid after this sample. A sample with a NaN or
  /// infinite entry is ignored (counted in rejected_samples()). A singular or ill-conditioned
  /// regression keeps the previous estimate (counted in failed_solves()); the model stays invalid
  /// until the first good solve of both the plant and the reference regression. O(1) in k; does
  /// not allocate (pass contiguous vectors: an Eigen::Ref to a strided expression is a copy).
  /// @throws std::invalid_argument if a vector's size is not n, m, n, p, p.
  bool observe(const Eigen::Ref<const Eigen::VectorXd>& x,
               const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& x_next,
               const Eigen::Ref<const Eigen::VectorXd>& r,
               const Eigen::Ref<const Eigen::VectorXd>& r_next);
  /// Identifier::observe: least squares has no use for exogenous instruments (ignored).
  bool observe(const Eigen::Ref<const Eigen::VectorXd>& x,
               const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& x_next,
               const Eigen::Ref<const Eigen::VectorXd>& r,
               const Eigen::Ref<const Eigen::VectorXd>& r_next,
               const Eigen::Ref<const Eigen::VectorXd>& /*exogenous*/) override {
    return observe(x, u, x_next, r, r_next);
  }

  const UncertainModel& model() const override { return model_; }
  /// ceil(sample_factor · (p² + n(n+m))): the number of samples after which the first estimate is
  /// computed (products that are integers up to rounding are not rounded up).
  std::int64_t first_estimate_after() const { return first_estimate_after_; }
  /// Forgets everything (new stage); the options and sizes are kept.
  void reset() override;

  const IdentifierOptions& options() const { return options_; }
  /// Samples ignored for a non-finite entry since construction or reset().
  std::int64_t rejected_samples() const { return rejected_; }
  /// Solves (plant or reference) rejected as singular or ill-conditioned since construction or
  /// reset().
  std::int64_t failed_solves() const { return failed_solves_; }
  /// Σ w: samples in the window (growing, sliding) or Σ λ_f^age (forgetting).
  double effective_samples() const { return effective_; }
  /// Reciprocal condition estimates of the last plant / reference solve attempt (0: singular).
  double plant_rcond() const { return plant_.rcond(); }
  double reference_rcond() const { return p_ > 0 ? reference_->rcond() : 1.0; }

  /// Number of solves attempted so far (changes when the model may have changed).
  std::int64_t updates() const override { return updates_; }

 private:
  void update();

  IdentifierOptions options_;
  Eigen::Index n_, m_, p_;
  double multiplier_;
  std::int64_t first_estimate_after_;
  detail::Regression plant_;
  // Sliding window only: the sums since the last restart. The reference regressions exist only
  // for p > 0.
  std::optional<detail::Regression> plant_shadow_, reference_, reference_shadow_;
  Eigen::MatrixXd ring_plant_, ring_reference_;  // sliding: one sample row per column
  Eigen::VectorXd row_plant_, row_reference_;
  Eigen::Index ring_head_{0};
  std::int64_t updates_{0};
  Eigen::Index in_window_{0};
  Eigen::Index shadow_count_{0};
  double effective_{0.0};
  std::int64_t rejected_{0};
  std::int64_t failed_solves_{0};
  bool plant_solved_{false};
  bool reference_solved_{false};
  UncertainModel model_;
};

/// Batch weighted least squares (for tests and checking): the estimate and bounds that the
/// identifier defines, from stored samples, by Householder QR of the stacked √w-weighted
/// regressor with explicitly computed residuals. One sample per column: X, X_next n×N, U m×N,
/// R, R_next p×N; `weights` (size N, default all 1) as Σ w with N = Σ w; forgetting is the weights
/// λ_f^(N−1−k). Uses options.bound, options.lambda and options.min_rcond; not sample_factor or
/// window (pass the samples of the window). Allocates.
/// @throws std::invalid_argument for inconsistent sizes or negative weights.
UncertainModel batch_least_squares(const IdentifierOptions& options, const Eigen::MatrixXd& X,
                                   const Eigen::MatrixXd& U, const Eigen::MatrixXd& X_next,
                                   const Eigen::MatrixXd& R, const Eigen::MatrixXd& R_next,
                                   const Eigen::VectorXd& weights = Eigen::VectorXd());

}  // namespace scl::sysid
