#pragma once
// Model-free Q-learning for LQT (Kiumarsi et al. 2014; thesis §III.A, Eqs. 7–8, 3.21–3.22;
// SPEC §4). q(X, u) = Zᵀ H Z, policy u = −K X with K = H_uu⁻¹ H_uX. Features φ(Z) are the upper
// triangle of Z Zᵀ with off-diagonal entries counted twice, so φ(Z)ᵀ h = Zᵀ H Z for
// h = upper triangle of H. One epoch holds sample_factor · d(d+1)/2 transitions; then
//   VI: φ(Z_k)ᵀ h_{j+1} = c_k + γ Z'ᵀ H_j Z'
//   PI: (φ(Z_k) − γ φ(Z'))ᵀ h_{j+1} = c_k
// with Z' = [X_{k+1}; −K_j X_{k+1}], solved by column-pivoted Householder QR of the
// column-equilibrated regressor (never the normal equations).
//
// Rank deficiency that does not touch the policy is accepted: with several reference
// oscillators, a_i² = r_i,1² + r_i,2²/ω_i² is constant along every trajectory, so the r–r
// diagonal features are exactly dependent and those kernel entries are not identifiable from
// data. If the regressor's null space has no component on a feature involving u (the entries
// that define K = H_uu⁻¹ H_uX), the update keeps the previous value of the unidentifiable
// entries and determines the rest; otherwise the epoch is rejected as rank-deficient.
//
// That is the thesis' estimator (Estimator::kEpoch). Estimator::kAllData solves each update on
// all the stage's transitions from sufficient statistics instead (README, "Learning under
// measurement noise", has its equations).
#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

namespace scl::agent {

/// kModelBased: the certainty-equivalent learner (README "Learning"): QLearner keeps its
/// kernel and schedule, the experiment layer sets each update's kernel from the identified
/// model's LQT Riccati solution (accept_kernel); observe() collects no statistics.
enum class Algorithm { kValueIteration, kPolicyIteration, kModelBased };

/// How the kernel is estimated from data (README, "Learning under measurement noise").
enum class Estimator {
  /// The thesis' estimator: each update solves the least squares of the last epoch alone.
  kEpoch,
  /// Every update solves on all the stage's transitions so far, from sufficient statistics
  /// accumulated in O(1) per step (instrumental-variable LSTD-Q; always with the constant
  /// feature). Consistent under white measurement noise with the lagged instrument.
  kAllData,
};

/// The instrument ψ_k of the all-data estimator.
enum class Instrument {
  /// ψ_k = [φ(W_k); 1], W_k = [X_{k-1}; u_k + K (X_k − X_{k-1})]: the previous measurement and
  /// the input with its measured-state feedback replaced by the previous measurement's. Neither
  /// contains the noise of X_k or X_{k+1}.
  kLagged,
  /// ψ_k = the regressor itself: ordinary least squares on all data (biased under noise).
  kNone,
  /// Two-stage least squares (overidentified): ψ_k = [φ(W_k); 1] with
  /// W_k = [X_{k-1}; u_{k-1}; u_k + K X_k] (previous measurement, previous input, this step's
  /// excitation), more instruments than kernel parameters, combined with the weight
  /// (Σ ψψᵀ)⁻¹. Consistent like kLagged (no noise of X_k or X_{k+1} in ψ_k) with less variance:
  /// the previous input predicts X_k's velocity change that X_{k-1} alone misses.
  kLagged2sls,
};

/// The most VI sweeps per update of LearnerOptions::sweeps = 0 (`auto`).
constexpr int kAutoSweeps = 10000;

struct LearnerOptions {
  Algorithm algorithm{Algorithm::kValueIteration};
  double sample_factor{2.0};   ///< epoch length = ceil(sample_factor · d(d+1)/2)
  double max_condition{1e10};  ///< reject an epoch whose equilibrated regressor is worse
  bool learning{true};         ///< false: the kernel is frozen (evaluation stages)
  /// Adds a constant to the regression, q(Z) = Zᵀ H Z + c. With measurement noise ν the Bellman
  /// equation has the constant E[νᵀQ1ν]/(1 − γ), which no quadratic feature can represent; without
  /// c it is forced into H (thesis and authors' code: no constant).
  bool constant_feature{false};
  Estimator estimator{Estimator::kAllData};
  /// Least squares by default. Two-stage least squares (consistent) is closer to K* on the MSD
  /// curricula's stage 3 and keeps converging with more data, but on short budgets its variance
  /// costs stability: tests/experiment/noisy_learning_test.cpp's 20 generated plants end 20/20
  /// stabilising with least squares, 18/20 with 2SLS (README, "Learning under measurement noise").
  Instrument instrument{Instrument::kNone};
  /// All-data estimator: the statistics are multiplied by this per step (1: no forgetting).
  double forgetting{1.0};
  /// All-data estimator with VI: value-iteration sweeps per update on the same statistics (at
  /// most this many; see sweep_tolerance).
  /// 0 (`auto`, the default): VI with least squares sweeps towards the fixed point of the
  /// statistics, at most kAutoSweeps, stopping at sweep_tolerance; PI and the instrumental
  /// variants one sweep. With least squares
  /// (Instrument::kNone) the sweeps after the first are taken only when the data fit the Bellman
  /// equation exactly (noise-free data; QLearner::consistent_data), so noisy data get one sweep
  /// per update whatever this says.
  int sweeps{0};
  /// All-data estimator with VI: an update stops sweeping once a sweep changes the kernel by at
  /// most this, ‖H_{j+1} − H_j‖_F ≤ tol · ‖H_{j+1}‖_F (0: always `sweeps` sweeps).
  double sweep_tolerance{1e-12};
  /// All-data estimator: steps between updates after the first (which comes after one epoch
  /// length, sample_factor · (d(d+1)/2 + 1) steps); 0: one epoch length.
  int update_every{0};
};

enum class UpdateStatus {
  kCollecting,         ///< epoch not complete
  kAccepted,
  kRankDeficient,      ///< regressor does not have full column rank (no PE)
  kIllConditioned,     ///< condition estimate above max_condition
  kNonFinite,          ///< NaN/inf in data or solution
  kSingularHuu,        ///< H_uu not invertible: no policy
  /// All-data estimator: H_uu not positive definite. The kernel of an LQ problem with R > 0
  /// has H_uu ≥ R, so the estimate is wrong, and its greedy policy would maximise the cost.
  kIndefiniteHuu,
  /// Model-based learner: the identified model's discounted LQT Riccati equation has no
  /// stabilising solution (or no model has been identified yet: kRankDeficient).
  kNoRiccatiSolution,
};
const char* to_string(UpdateStatus s);

struct UpdateOutcome {
  UpdateStatus status{UpdateStatus::kCollecting};
  double condition{0.0};  ///< estimate from the R factor (|r_11| / |r_kk|) over its rank
  Eigen::Index rank{0};   ///< numerical rank of the regressor (< d(d+1)/2: some entries kept)
  bool H_uu_positive_definite{true};
  int sweeps{0};  ///< all-data estimator: sweeps taken by this update
  bool updated() const { return status == UpdateStatus::kAccepted; }
  bool attempted() const { return status != UpdateStatus::kCollecting; }
};

/// Number of kernel parameters d(d+1)/2.
inline Eigen::Index feature_count(Eigen::Index d) { return d * (d + 1) / 2; }
/// φ(Z) into `phi` (size d(d+1)/2). Does not allocate.
void features(const Eigen::Ref<const Eigen::VectorXd>& Z, Eigen::Ref<Eigen::VectorXd> phi);
/// Symmetric H from its upper triangle h (inverse of the packing used by features()).
void unpack(const Eigen::Ref<const Eigen::VectorXd>& h, Eigen::Ref<Eigen::MatrixXd> H);

class QLearner {
 public:
  /// nx = n + p (size of X), ma agent inputs, γ the discount, H0 the initial kernel
  /// (d x d, d = nx + ma).
  QLearner(const LearnerOptions& options, Eigen::Index nx, Eigen::Index ma, double gamma,
           const Eigen::MatrixXd& H0);
  QLearner(const QLearner&) = delete;
  QLearner& operator=(const QLearner&) = delete;

  /// Records the transition (X_k, u_a,k, c_k, X_{k+1}); at the end of an epoch solves for the
  /// next kernel. On rejection H and K are kept. Does not allocate, also not in the epoch's
  /// update (every workspace is sized in the constructor; tests/no_malloc checks it).
  UpdateOutcome observe(const Eigen::Ref<const Eigen::VectorXd>& X,
                        const Eigen::Ref<const Eigen::VectorXd>& u_a, double cost,
                        const Eigen::Ref<const Eigen::VectorXd>& X_next);

  /// u = −K X. Does not allocate.
  void act(const Eigen::Ref<const Eigen::VectorXd>& X, Eigen::Ref<Eigen::VectorXd> u) const {
    u.noalias() = -K_ * X;
  }
  const Eigen::MatrixXd& H() const { return H_; }
  const Eigen::MatrixXd& K() const { return K_; }
  /// Steps between kernel updates (for the epoch estimator also the rows of one regression).
  Eigen::Index epoch_length() const { return rows_; }
  /// The most updates `steps` observations can attempt (to size a record of them).
  std::int64_t max_updates(std::int64_t steps) const {
    const std::int64_t first = rows_;
    const bool epoch = options_.estimator == Estimator::kEpoch &&
                       options_.algorithm != Algorithm::kModelBased;
    if (epoch || options_.update_every <= 0 || steps < first)
      return steps / first;
    return 1 + (steps - first) / options_.update_every;
  }
  /// All-data estimator: transitions in the statistics (the first of each trajectory has no
  /// lagged instrument and is left out).
  std::int64_t samples() const { return samples_; }
  /// Sets the kernel (e.g. a transferred one) and derives K. Returns false if H_uu is singular
  /// (then K is zero).
  bool set_kernel(const Eigen::MatrixXd& H);
  /// A kernel update from outside the learner (Algorithm::kModelBased): accepts H (d x d) if
  /// finite with H_uu positive definite, as an estimated update is; otherwise keeps the kernel
  /// and says why. Does not allocate.
  UpdateOutcome accept_kernel(const Eigen::Ref<const Eigen::MatrixXd>& H);
  /// Whether an update is due at this step on the all-data schedule (the first after
  /// epoch_length() steps, then every update_every): the all-data estimator's own clock, and the
  /// model-based learner's (its caller asks once per step). Does not allocate.
  bool update_due();
  /// Least squares on all data: whether full blocks of rows are folded into R by the AVX2 build
  /// of the fold (on by default where the CPU has AVX2). Both builds add in the same order
  /// (bitwise the same R); the switch is for the test that checks it.
  bool wide_vectors() const { return wide_; }
  void set_wide_vectors(bool on) { wide_ = on && avx2_available(); }
  static bool avx2_available();

 private:
  bool derive_gain();
  UpdateOutcome solve();
  UpdateOutcome observe_all_data(const Eigen::Ref<const Eigen::VectorXd>& X,
                                 const Eigen::Ref<const Eigen::VectorXd>& u_a, double cost,
                                 const Eigen::Ref<const Eigen::VectorXd>& X_next);
  UpdateOutcome solve_all_data();
  /// h_prev_ = the current kernel (and constant) in the equilibrated coordinates of scale_.
  void scaled_previous_kernel();
  /// Sets out's rank and condition; false (with out's status) for a rank of 0, a condition above
  /// max_condition, or a null space that touches a policy feature.
  bool admissible(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr, UpdateOutcome* out);
  /// Whether the null space of a rank-deficient qr touches a feature involving an agent input
  /// (then the update is rejected as rank-deficient: K would not be determined).
  bool null_space_touches_policy(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                                 Eigen::Index rank);
  /// Removes from h_ (a change in scaled coordinates) its component in the null space of qr
  /// (after null_space_touches_policy() for the same qr and rank).
  void remove_null_space_component(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                                   Eigen::Index rank);
  /// Accepts h_ (unscaled candidate) if finite with invertible H_uu (all-data estimator: positive
  /// definite); swaps it in and derives K. Otherwise sets out's status and keeps the kernel.
  void accept_candidate(UpdateOutcome* out);
  /// g = packed SᵀHS over the X features, S = [I; −K]: Z'ᵀHZ' = φ_x(X')ᵀ g.
  void target_kernel_features();
  /// h_ = the basic least-squares solution of qr for rhs (overwritten): what
  /// ColPivHouseholderQR::solve computes, in the same order, without its temporary.
  void solve_least_squares(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                           Eigen::Ref<Eigen::VectorXd> rhs);

  LearnerOptions options_;
  Eigen::Index nx_, ma_, d_, nf_, nc_, rows_;  // nc_ = nf_ (+1 with the constant feature)
  double c_{0.0};
  double gamma_;
  Eigen::MatrixXd H_, K_;
  // Epoch workspace, sized once.
  Eigen::MatrixXd Phi_;
  Eigen::VectorXd b_;
  Eigen::Index filled_{0};
  Eigen::VectorXd Z_, Zn_, phi_, phin_;
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr_;
  Eigen::VectorXd scale_, h_;
  Eigen::MatrixXd H_candidate_;
  Eigen::VectorXd h_prev_, rhs_;
  Eigen::VectorXd HZn_;           ///< H Z' (per step)
  Eigen::MatrixXd null_;          ///< nc x nc: null-space basis of a rank-deficient regressor
  Eigen::FullPivLU<Eigen::MatrixXd> lu_;  ///< of H_uu (m_a x m_a)
  Eigen::LLT<Eigen::MatrixXd> llt_;       ///< of the candidate's H_uu
  Eigen::MatrixXd gain_rhs_;      ///< m_a x nx: the LU solve for K
  std::vector<bool> policy_feature_;  ///< feature involves an agent input

  /// 2SLS: with `factorise` (the first sweep of an update: Σψψᵀ is the same for its others)
  /// factorises L Lᵀ = D Σψψᵀ D + εI (D = row_scale_, diag(Σψ∘ψ)^(-1/2)); applies L⁻¹ to the
  /// rows of sys_ (already scaled by D); false if the factor fails. Does not allocate.
  bool whiten_rows(bool factorise);
  /// 2SLS: L⁻¹ applied to sys_rhs_ (already scaled by D).
  void whiten_rhs();

  // Least squares on all data (Instrument::kNone) keeps the square root of its statistics:
  // the upper triangular R_ (N x N, N = nc + nfx + 1) with RᵀR = Σ w wᵀ, w = [φ(Z); 1; φ_x(X'); c]
  // (the triangle of a QR factorisation of the data matrix whose rows are the w's). Rows are
  // buffered (rowbuf_, kFoldRows of them) and folded in by structured Householder reflections,
  // 2N² flops per row (full blocks of rows by an SSE2 or, where the CPU has it, an AVX2 build
  // that add in the same fixed order: bitwise the same R on any x86-64). Its blocks stand where
  // the instrumental variants use their statistics: R11 for A1, R12 for A2, r13 for bc (the
  // equations of the instrumental variants multiplied by R11⁻ᵀ), so every rank and condition
  // decision sees the data's condition, not its square.
  bool sqrt_form() const { return Rf_.size() > 0; }
  /// Folds the buffered rows into R_. Does not allocate.
  void fold_rows();
  static constexpr Eigen::Index kFoldRows = 32;
  bool wide_{avx2_available()};
  Eigen::MatrixXd Rf_, rowbuf_;
  Eigen::MatrixXd sweep_M_;  ///< VI sweeps of full rank: h_{j+1} = h0 + γ c_j hc + γ M g_j
  Eigen::VectorXd sweep_h0_, sweep_hc_, sweep_lower_;
  /// Least squares with VI: whether the data fit the Bellman equation of the kernel the update
  /// started from (kernel constant c_start; g_ its target features) to a relative residual of at
  /// most kConsistentResidual. Only then are further sweeps taken: on noise-free data the
  /// statistics determine the Bellman operator, and its fixed point is the optimum; under noise
  /// sweeping to the fixed point of the noisy operator diverges (measured on the generated plants
  /// with σ = 1e-3: median gain error 1.0 against 0.15 with one sweep per update).
  bool consistent_data(double c_start);
  static constexpr double kConsistentResidual = 1e-8;
  int max_sweeps_{1};  ///< options_.sweeps with `auto` resolved
  Eigen::VectorXd fold_u_;
  Eigen::Index buffered_{0}, nsq_{0};

  // The instrumental variants: A1 = Σ ψ [φ(Z); 1]ᵀ, A2 = Σ ψ φ_x(X')ᵀ, bc = Σ ψ c, psi_sq = Σ ψ∘ψ;
  // 2SLS also Spp = Σ ψψᵀ (nq_ instruments; nq_ = nc_ for the just-identified ones).
  Eigen::Index nfx_{0}, nq_{0};
  Eigen::MatrixXd Spp_, Wm_;
  Eigen::VectorXd U_prev_;
  Eigen::LLT<Eigen::MatrixXd> llt_w_;
  std::int64_t samples_{0};
  Eigen::MatrixXd A1_, A2_, sys_, G_, Mpi_;
  /// The instrumental variants' rows not yet in the sums (buffered_ of them, one per column):
  /// ψ, and y = [φ(Z); 1; φ_x(X'); c]. Added kFoldRows at a time and before every solve.
  Eigen::MatrixXd ivbuf_psi_, ivbuf_y_;
  /// Adds the buffered rows to Spp, A1, A2, bc and psi_sq, bitwise as adding them one by one.
  /// Does not allocate.
  void add_instrument_rows();
  Eigen::VectorXd bc_, psi_sq_, psi_, phix_, W_, X_prev_, X_next_prev_, g_, row_scale_,
      sys_rhs_;
  Eigen::MatrixXd SHS_, HS_, null_full_, H_saved_, K_saved_;
  bool chained_{false};  ///< X_next_prev_ holds the previous transition's X'
  bool first_update_done_{false};
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr_sq_;
};

}  // namespace scl::agent
