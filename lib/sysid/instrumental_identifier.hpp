#pragma once
// Online instrumental-variable identification of [A B] from measured data (issue 17). With
// y_k = x_k + v_k (white measurement noise), x_{k+1} = A x_k + B u_k and u_k a feedback of y_k,
// least squares regresses y_{k+1} on φ_k = [y_k; u_k] whose residual
//   ε_k = y_{k+1} − [A B] φ_k = v_{k+1} − A v_k                                          (1)
// is correlated with φ_k (through v_k, and through u_k ∋ −K v_k): biased, and its bounds do not
// contain the plant. Instruments uncorrelated with (1) but correlated with φ_k:
//   z_k = [y_{k−1}; u_{k−1}; e_k]
// y_{k−1}, u_{k−1} depend on v_{k−1} and older noise only; e_k (the `exogenous` signals, the
// agent's excitation sample of step k) is drawn independently of every noise sample. The
// exogenous part is needed under feedback: with u_k = −K y_k + e_k and K fixed, every
// instrument from the past predicts u_k as −K ŷ_k, so [y_{k−1}; u_{k−1}] alone leave [A B]
// unidentified along [I; −K] (the rank of E[z φᵀ] is n); only the excitation separates B from A.
// With L = n + m + e >= q = n + m instruments, two-stage least squares (Söderström & Stoica,
// "System Identification" §8.2, the weight (ΣzzᵀZ)⁻¹):
//   Θᵀ = H Σ z y₊ᵀ,  H = M⁻¹ S_φz S_zz⁻¹,  M = S_φz S_zz⁻¹ S_zφ                            (2)
// Covariance: Θᵀ − Θ_trueᵀ = H Σ z_k ε_kᵀ, so Var(θ_i) = H Ω_i Hᵀ with Ω_i = Var(Σ z_k ε_ki).
// (1) is MA(1): ε_ki = v_{k+1,i} − Σ_j a_ij v_kj. With Σ_v = diag(s) (independent noise per
// state, as lib/signal's measurement noise), summing by noise sample,
//   Ω_i = s_i Σ (z_{k−1} − a_ii z_k)(z_{k−1} − a_ii z_k)ᵀ + (Σ_{j≠i} a_ij² s_j) Σ z_k z_kᵀ     (3)
// over consecutive pairs: the lag-1 (Newey–West truncated at 1, exact for MA(1)) sandwich with
// the lag-0 and lag-1 autocovariances tied to one noise variance per state. Written as (3) it is
// positive semidefinite; the free lag-0/lag-1 estimate σ̂²S_zz + γ̂(S₁ + S₁ᵀ) is not, and with
// A ≈ I (small dt) its two terms cancel to O(ω²dt²) of each, below their sampling error. s is
// fitted to the residuals' lag-1 autocovariance Γ₁ = −A Σ_v column by column; any lag-0 residual
// variance beyond (3)'s (e.g. process noise) is added as a white term. Half-width = the bound
// multiplier (√3 or λ) times the standard deviation, as least squares.
//
// Running sums (O(d²) per sample, d = L + q + n; the solve O(d³), independent of k): Σ s sᵀ of
// s_k = [z_k; φ_k; y_{k+1}] and, over consecutive pairs, Σ s_k s_{k−1}ᵀ. A sample whose x is not
// the previous sample's x_next (a new episode, a rejected sample) starts a new lag chain: it only
// provides the next sample's instruments. The instruments' Σ z_{k−1}z_{k−1}ᵀ and Σ z_k z_kᵀ over
// pairs are S_zz less the last, resp. the first, sample of every run of chained samples, so
// diag(H P Hᵀ) for them is diag(M⁻¹) (H S_zz Hᵀ = M⁻¹) less those samples' (H z)²: two of the
// three O(q L²) quadratic forms of (3) are O(q L) per run. The solve works on square-root
// factors: S_zz = Dz L Lᵀ Dz (equilibrated Cholesky), X = L⁻¹ Dz⁻¹ [S_zφ S_zy], M = X_φᵀ X_φ =
// Dm Lm Lmᵀ Dm; its products are register-blocked (four rows by four columns of independent
// sums), built for SSE2 and AVX2 with the same results. tests/sysid/instrumental_test.cpp checks
// it against (2)-(3) evaluated in long double. Growing window only. The reference rows F are
// noise-free: least squares (detail::Regression, square-root form, as LeastSquaresIdentifier).
#include <Eigen/Dense>
#include <cstdint>
#include <optional>

#include "sysid/identifier.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "sysid/regression.hpp"
#include "sysid/uncertain_model.hpp"

namespace scl::sysid {

class InstrumentalIdentifier final : public Identifier {
 public:
  /// n states, m inputs, p reference states, `exogenous` >= 0 exogenous instruments per sample.
  /// @throws std::invalid_argument for invalid options, a window other than growing, n < 1,
  ///   m < 0, p < 0 or exogenous < 0.
  InstrumentalIdentifier(const IdentifierOptions& options, Eigen::Index n, Eigen::Index m,
                         Eigen::Index p, Eigen::Index exogenous);

  /// As LeastSquaresIdentifier::observe, with the exogenous instruments e_k (size `exogenous`).
  /// An exogenous signal that is identically zero is left out of the instruments. A solve is
  /// rejected (failed_solves(), the previous estimate kept) when S_zz or M of (2), equilibrated,
  /// has a reciprocal condition estimate below min_rcond, or fewer than n + m instruments carry
  /// data. Does not allocate.
  /// @throws std::invalid_argument if a vector's size is not n, m, n, p, p, exogenous.
  bool observe(const Eigen::Ref<const Eigen::VectorXd>& x,
               const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& x_next,
               const Eigen::Ref<const Eigen::VectorXd>& r,
               const Eigen::Ref<const Eigen::VectorXd>& r_next,
               const Eigen::Ref<const Eigen::VectorXd>& exogenous) override;

  const UncertainModel& model() const override { return model_; }
  std::int64_t updates() const override { return updates_; }
  void reset() override;

  const IdentifierOptions& options() const { return options_; }
  /// ceil(sample_factor · (p² + n(n+m))), as LeastSquaresIdentifier.
  std::int64_t first_estimate_after() const { return first_estimate_after_; }
  std::int64_t rejected_samples() const { return rejected_; }
  std::int64_t failed_solves() const { return failed_solves_; }
  /// Samples in the instrumental sums (those with a predecessor in their lag chain).
  double effective_samples() const { return count_; }
  /// Reciprocal condition estimates of S_zz and M at the last plant solve attempt (0: singular).
  double instrument_rcond() const { return rcond_zz_; }
  double plant_rcond() const { return rcond_m_; }
  /// Fitted measurement-noise variance per state (diag Σ_v) at the last good solve.
  const Eigen::VectorXd& noise_variance() const { return noise_var_; }

  /// Whether the solve and the running sums run their AVX2 build (on where the CPU has AVX2).
  /// Both builds give the same bits; the switch is for the test that shows it.
  bool wide_vectors() const { return wide_; }
  void set_wide_vectors(bool on) { wide_ = on && avx2_available(); }
  static bool avx2_available();

 private:
  friend struct InstrumentalKernels;  // the solve's arithmetic (instrumental_identifier.cpp)
  void update();
  bool solve_plant();

  IdentifierOptions options_;
  Eigen::Index n_, m_, p_, e_, q_, l_, d_;
  double multiplier_;
  std::int64_t first_estimate_after_;
  std::optional<detail::Regression> reference_;
  Eigen::VectorXd row_reference_;
  // Running sums and the lag chain. A run is a maximal sequence of chained samples, each the
  // successor of the one before (have_s_prev_: a run is open, its last sample in s_prev_).
  // P11 = Σ_pairs z_k z_kᵀ is S_zz less the first sample of every run, P00 = Σ_pairs z_{k−1}
  // z_{k−1}ᵀ is S_zz less the last sample of every run: kept as those few samples (up to
  // kListedRuns runs; beyond, as their sums starts_sum_ and ends_sum_, always kept).
  static constexpr Eigen::Index kListedRuns = 8;
  void open_run();
  void close_run();
  Eigen::MatrixXd s0_, s1_, starts_, ends_, starts_sum_, ends_sum_;
  Eigen::Index runs_started_{0}, runs_closed_{0};
  Eigen::VectorXd s_, s_prev_, phi_prev_, x_next_prev_;
  bool have_phi_prev_{false}, have_s_prev_{false};
  double count_{0.0}, pairs_{0.0};
  // Solve workspace (sized at construction).
  Eigen::MatrixXd tz_, tz_inv_, x_, mm_, tm_, tm_inv_, u_, y_, ht_, v_, theta_new_, theta_,
      cw_, g1_;
  Eigen::MatrixXd xs_, tzt_, xt_, hr_, cq_, tw_;
  Eigen::VectorXd wz_, wm_, d00_, d10_, d11_, piv_;
  Eigen::VectorXd noise_var_, noise_new_;
  double rcond_zz_{0.0}, rcond_m_{0.0};
  std::int64_t updates_{0};
  std::int64_t rejected_{0};
  std::int64_t failed_solves_{0};
  bool plant_solved_{false};
  bool reference_solved_{false};
  UncertainModel model_;
  bool wide_{avx2_available()};
};

}  // namespace scl::sysid
