#include "agent/q_learner.hpp"

#include "common/cpu.hpp"

#include <cassert>
#if defined(__x86_64__)
#include <immintrin.h>
#endif
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace scl::agent {

const char* to_string(UpdateStatus s) {
  switch (s) {
    case UpdateStatus::kCollecting: return "collecting";
    case UpdateStatus::kAccepted: return "accepted";
    case UpdateStatus::kRankDeficient: return "rank-deficient regressor (insufficient excitation)";
    case UpdateStatus::kIllConditioned: return "ill-conditioned regressor";
    case UpdateStatus::kNonFinite: return "non-finite data or solution";
    case UpdateStatus::kSingularHuu: return "singular H_uu";
    case UpdateStatus::kIndefiniteHuu: return "H_uu not positive definite";
    case UpdateStatus::kNoRiccatiSolution: return "no stabilising Riccati solution for the identified model";
  }
  return "?";
}

void features(const Eigen::Ref<const Eigen::VectorXd>& Z, Eigen::Ref<Eigen::VectorXd> phi) {
  const Eigen::Index d = Z.size();
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < d; ++i) {
    phi(k++) = Z(i) * Z(i);
    for (Eigen::Index j = i + 1; j < d; ++j) phi(k++) = 2.0 * Z(i) * Z(j);
  }
}

void unpack(const Eigen::Ref<const Eigen::VectorXd>& h, Eigen::Ref<Eigen::MatrixXd> H) {
  const Eigen::Index d = H.rows();
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = i; j < d; ++j) {
      H(i, j) = h(k);
      H(j, i) = h(k);
      ++k;
    }
}

namespace {
// Instruments of the all-data estimator: the regressor's columns, or for 2SLS the features of
// W = [X_{k-1}; u_{k-1}; e_k] and the constant.
Eigen::Index instrument_count(const LearnerOptions& o, Eigen::Index nx, Eigen::Index ma,
                              Eigen::Index nc) {
  if (o.estimator != Estimator::kAllData) return 0;
  return o.instrument == Instrument::kLagged2sls ? feature_count(nx + 2 * ma) + 1 : nc;
}
}  // namespace

QLearner::QLearner(const LearnerOptions& options, Eigen::Index nx, Eigen::Index ma, double gamma,
                   const Eigen::MatrixXd& H0)
    : options_(options),
      nx_(nx),
      ma_(ma),
      d_(nx + ma),
      nf_(feature_count(nx + ma)),
      nc_(nf_ + (options.constant_feature || (options.estimator == Estimator::kAllData &&
                                               options.algorithm != Algorithm::kModelBased)
                     ? 1
                     : 0)),
      gamma_(gamma),
      // Sized here, not assigned later: LLT(size) leaves its info() unset, and copying that
      // enum is undefined behaviour (UBSan reports it).
      lu_(ma, ma),
      llt_(ma),
      nq_(instrument_count(options, nx, ma, nc_)),
      llt_w_(options.instrument == Instrument::kLagged2sls ? nq_ : 0) {
  if (nx < 1 || ma < 1) throw std::invalid_argument("QLearner: empty state or input");
  if (H0.rows() != d_ || H0.cols() != d_) throw std::invalid_argument("QLearner: H0 must be d x d");
  if (!(options.sample_factor >= 1.0))
    throw std::invalid_argument("QLearner: sample_factor must be >= 1 (need as many samples as parameters)");
  if (!(options.forgetting > 0.0 && options.forgetting <= 1.0))
    throw std::invalid_argument("QLearner: forgetting must be in (0, 1]");
  if (options.sweeps < 0) throw std::invalid_argument("QLearner: sweeps must be >= 0 (0: auto)");
  // `auto`: least-squares VI sweeps while the data are consistent (consistent_data); the
  // instrumental variants are for noisy data, where one sweep per update is the robust choice.
  max_sweeps_ = options.sweeps > 0 ? options.sweeps
                : options.algorithm == Algorithm::kValueIteration &&
                        options.instrument == Instrument::kNone
                    ? kAutoSweeps
                    : 1;
  if (!(options.sweep_tolerance >= 0.0))
    throw std::invalid_argument("QLearner: sweep_tolerance must be >= 0");
  rows_ = static_cast<Eigen::Index>(std::ceil(options.sample_factor * static_cast<double>(nc_)));
  const bool model_based = options.algorithm == Algorithm::kModelBased;
  const bool epoch = options.estimator == Estimator::kEpoch && !model_based;
  // The epoch estimator holds one epoch's regression; the all-data one only its statistics.
  Phi_.resize(epoch ? rows_ : 0, nc_);
  b_.resize(epoch ? rows_ : 0);
  Z_.resize(d_);
  Zn_.resize(d_);
  phi_.resize(nf_);
  phin_.resize(nf_);
  if (epoch) qr_ = Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(rows_, nc_);
  scale_.resize(nc_);
  h_.resize(nc_);
  H_candidate_.resize(d_, d_);
  h_prev_.resize(nc_);
  rhs_.resize(epoch ? rows_ : 0);
  if (!epoch && !model_based) {
    nfx_ = feature_count(nx_);
    if (options.instrument == Instrument::kNone) {
      nsq_ = nc_ + nfx_ + 1;
      Rf_ = Eigen::MatrixXd::Zero(nsq_, nsq_);
      rowbuf_ = Eigen::MatrixXd::Zero(kFoldRows, nsq_);
      sweep_lower_.resize(nfx_);
      fold_u_.resize(kFoldRows);

    } else {
      A1_ = Eigen::MatrixXd::Zero(nq_, nc_);
      A2_ = Eigen::MatrixXd::Zero(nq_, nfx_);
      bc_ = Eigen::VectorXd::Zero(nq_);
      ivbuf_psi_ = Eigen::MatrixXd::Zero(nq_, kFoldRows);
      ivbuf_y_ = Eigen::MatrixXd::Zero(nc_ + nfx_ + 1, kFoldRows);
    }
    psi_sq_ = Eigen::VectorXd::Zero(nq_);
    if (options.algorithm == Algorithm::kValueIteration && max_sweeps_ > 1) {
      sweep_M_.resize(nc_, nfx_);
      sweep_h0_.resize(nc_);
      sweep_hc_.resize(nc_);
    }
    psi_.resize(nq_);
    phix_.resize(nfx_);
    const bool two_stage = options.instrument == Instrument::kLagged2sls;
    W_.resize(two_stage ? nx_ + 2 * ma_ : d_);
    X_prev_.resize(nx_);
    X_next_prev_.resize(nx_);
    U_prev_.resize(ma_);
    if (two_stage) {
      Spp_ = Eigen::MatrixXd::Zero(nq_, nq_);
      Wm_.resize(nq_, nq_);
    }
    g_.resize(nfx_);
    row_scale_.resize(nq_);
    sys_.resize(nq_, nc_);
    sys_rhs_.resize(nq_);
    SHS_.resize(nx_, nx_);
    HS_.resize(d_, nx_);
    if (options.algorithm == Algorithm::kPolicyIteration) {
      G_.resize(nq_, nf_);
      Mpi_.resize(nfx_, nf_);
    }
    qr_sq_ = Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(nq_, nc_);
    null_full_.resize(nc_, nc_);
    H_saved_.resize(d_, d_);
    K_saved_.resize(ma_, nx_);
  }
  HZn_.resize(d_);
  null_.resize(nc_, nc_);
  gain_rhs_.resize(ma_, nx_);
  for (Eigen::Index i = 0; i < d_; ++i)
    for (Eigen::Index j = i; j < d_; ++j) policy_feature_.push_back(i >= nx_ || j >= nx_);
  if (nc_ > nf_) policy_feature_.push_back(false);
  K_ = Eigen::MatrixXd::Zero(ma_, nx_);
  H_ = H0;
  derive_gain();
}

bool QLearner::set_kernel(const Eigen::MatrixXd& H) {
  if (H.rows() != d_ || H.cols() != d_) throw std::invalid_argument("set_kernel: H must be d x d");
  H_ = H;
  return derive_gain();
}

UpdateOutcome QLearner::accept_kernel(const Eigen::Ref<const Eigen::MatrixXd>& H) {
  UpdateOutcome out;
  out.rank = nc_;
  out.condition = 1.0;
  if (H.rows() != d_ || H.cols() != d_ || !H.allFinite()) {
    out.status = UpdateStatus::kNonFinite;
    return out;
  }
  H_candidate_ = H;
  llt_.compute(H_candidate_.bottomRightCorner(ma_, ma_));
  out.H_uu_positive_definite = llt_.info() == Eigen::Success;
  if (!out.H_uu_positive_definite) {
    out.status = UpdateStatus::kIndefiniteHuu;
    return out;
  }
  H_.swap(H_candidate_);
  derive_gain();
  out.status = UpdateStatus::kAccepted;
  return out;
}

bool QLearner::update_due() {
  const Eigen::Index period =
      first_update_done_ && options_.update_every > 0 ? options_.update_every : rows_;
  if (++filled_ < period) return false;
  filled_ = 0;
  first_update_done_ = true;
  return true;
}

bool QLearner::derive_gain() {
  lu_.compute(H_.bottomRightCorner(ma_, ma_));
  if (!lu_.isInvertible() || !H_.allFinite()) {
    K_.setZero();
    return false;
  }
  // K = H_uu⁻¹ H_uX as FullPivLU::solve computes it (P A Q = L U, full rank here), into the
  // preallocated gain_rhs_ instead of solve()'s temporary: c = P b, L c' = c, U c'' = c',
  // K = Q c''.
  gain_rhs_.noalias() = lu_.permutationP() * H_.bottomLeftCorner(ma_, nx_);
  lu_.matrixLU().triangularView<Eigen::UnitLower>().solveInPlace(gain_rhs_);
  lu_.matrixLU().triangularView<Eigen::Upper>().solveInPlace(gain_rhs_);
  const auto& q = lu_.permutationQ().indices();
  for (Eigen::Index i = 0; i < ma_; ++i) K_.row(q(i)) = gain_rhs_.row(i);
  return K_.allFinite();
}

void QLearner::solve_least_squares(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                                   Eigen::Ref<Eigen::VectorXd> rhs) {
  const Eigen::Index rows = rhs.size();
  // ColPivHouseholderQR::_solve_impl: c = Qᵀ b over the nonzero pivots, R11 c' = c, then
  // scattered by the column permutation (zero on the dependent columns). Qᵀ b applies the
  // reflectors H_0, H_1, ... in turn, as HouseholderSequence does for a vector, but on a
  // fixed one-column block: Eigen's version, on a dynamic-column block, evaluates each
  // reflector's τv into a heap temporary. The arithmetic is the same.
  const Eigen::Index nz = qr.nonzeroPivots();
  if (nz == 0) {
    h_.setZero();
    return;
  }
  const Eigen::MatrixXd& packed = qr.matrixQR();
  double workspace = 0.0;
  for (Eigen::Index k = 0; k < nz; ++k)
    rhs.tail(rows - k).applyHouseholderOnTheLeft(packed.col(k).tail(rows - k - 1),
                                                  qr.hCoeffs()(k), &workspace);
  qr.matrixQR().topLeftCorner(nz, nz).triangularView<Eigen::Upper>().solveInPlace(rhs.head(nz));
  const auto& perm = qr.colsPermutation().indices();
  for (Eigen::Index i = 0; i < nz; ++i) h_(perm(i)) = rhs(i);
  for (Eigen::Index i = nz; i < nc_; ++i) h_(perm(i)) = 0.0;
}

UpdateOutcome QLearner::observe(const Eigen::Ref<const Eigen::VectorXd>& X,
                                const Eigen::Ref<const Eigen::VectorXd>& u_a, double cost,
                                const Eigen::Ref<const Eigen::VectorXd>& X_next) {
  if (!options_.learning || options_.algorithm == Algorithm::kModelBased) return {};
  if (options_.estimator == Estimator::kAllData) return observe_all_data(X, u_a, cost, X_next);
  Z_.head(nx_) = X;
  Z_.tail(ma_) = u_a;
  Zn_.head(nx_) = X_next;
  Zn_.tail(ma_).noalias() = -K_ * X_next;  // the policy's own action, no excitation
  features(Z_, phi_);
  if (options_.algorithm == Algorithm::kValueIteration) {
    Phi_.row(filled_).head(nf_) = phi_.transpose();
    if (nc_ > nf_) Phi_(filled_, nf_) = 1.0;
    HZn_.noalias() = H_ * Zn_;
    b_(filled_) = cost + gamma_ * (Zn_.dot(HZn_) + c_);
  } else {
    features(Zn_, phin_);
    Phi_.row(filled_).head(nf_) = (phi_ - gamma_ * phin_).transpose();
    if (nc_ > nf_) Phi_(filled_, nf_) = 1.0 - gamma_;
    b_(filled_) = cost;
  }
  ++filled_;
  if (filled_ < rows_) return {};
  filled_ = 0;
  return solve();
}

UpdateOutcome QLearner::solve() {
  UpdateOutcome out;
  if (!Phi_.allFinite() || !b_.allFinite()) {
    out.status = UpdateStatus::kNonFinite;
    return out;
  }
  // Equilibrate columns so the rank decision and the condition estimate do not depend on the
  // physical units of the signals.
  for (Eigen::Index j = 0; j < nc_; ++j) {
    const double s = Phi_.col(j).norm();
    scale_(j) = s > 0.0 ? 1.0 / s : 0.0;
  }
  if ((scale_.array() == 0.0).any()) {
    out.status = UpdateStatus::kRankDeficient;
    return out;
  }
  Phi_ = Phi_ * scale_.asDiagonal();
  qr_.setThreshold(1e-11);
  qr_.compute(Phi_);
  // Solve for the change from the previous kernel, so entries outside the identifiable
  // subspace keep their previous values.
  scaled_previous_kernel();
  if (!admissible(qr_, &out)) return out;
  rhs_.noalias() = b_ - Phi_ * h_prev_;
  solve_least_squares(qr_, rhs_);  // basic solution: zero change on the dependent columns
  h_ += h_prev_;
  h_.array() *= scale_.array();
  accept_candidate(&out);
  return out;
}

void QLearner::scaled_previous_kernel() {
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < d_; ++i)
    for (Eigen::Index j = i; j < d_; ++j, ++k) h_prev_(k) = H_(i, j) / scale_(k);
  if (nc_ > nf_) h_prev_(nf_) = c_ / scale_(nf_);
}

bool QLearner::admissible(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                          UpdateOutcome* out) {
  const auto& R = qr.matrixR();
  const Eigen::Index rank = qr.rank();
  out->rank = rank;
  if (rank == 0) {
    out->status = UpdateStatus::kRankDeficient;
    return false;
  }
  out->condition = std::abs(R(0, 0)) / std::abs(R(rank - 1, rank - 1));
  if (!(out->condition <= options_.max_condition)) {
    out->status = UpdateStatus::kIllConditioned;
    return false;
  }
  if (rank < nc_ && null_space_touches_policy(qr, rank)) {
    out->status = UpdateStatus::kRankDeficient;
    return false;
  }
  return true;
}

bool QLearner::null_space_touches_policy(const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr,
                                         Eigen::Index rank) {
  // Null space of R P' is P [−R11⁻¹ R12; I].
  const auto& R = qr.matrixR();
  const Eigen::Index nn = nc_ - rank;
  // One triangular solve per null-space column: the blocked matrix solve would take its
  // workspace from the heap for large kernels.
  auto N_top = null_.topLeftCorner(rank, nn);
  N_top = -R.topRightCorner(rank, nn);
  for (Eigen::Index c = 0; c < nn; ++c)
    R.topLeftCorner(rank, rank).triangularView<Eigen::Upper>().solveInPlace(N_top.col(c));
  const auto& perm = qr.colsPermutation().indices();
  for (Eigen::Index c = 0; c < nn; ++c) {
    const double norm = std::sqrt(N_top.col(c).squaredNorm() + 1.0);
    for (Eigen::Index i = 0; i < nc_; ++i) {
      const double v = i < rank ? N_top(i, c) : (i - rank == c ? 1.0 : 0.0);
      if (policy_feature_[static_cast<std::size_t>(perm(i))] && std::abs(v) > 1e-6 * norm)
        return true;
    }
  }
  return false;
}

void QLearner::remove_null_space_component(
    const Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr, Eigen::Index rank) {
  // null_'s top rank x nn block holds −R11⁻¹ R12 from null_space_touches_policy().
  const Eigen::Index nn = nc_ - rank;
  const auto& perm = qr.colsPermutation().indices();
  for (Eigen::Index c = 0; c < nn; ++c) {
    auto v = null_full_.col(c);
    for (Eigen::Index i = 0; i < nc_; ++i)
      v(perm(i)) = i < rank ? null_(i, c) : (i - rank == c ? 1.0 : 0.0);
    for (Eigen::Index p = 0; p < c; ++p) v -= null_full_.col(p).dot(v) * null_full_.col(p);
    v.normalize();
    h_ -= v.dot(h_) * v;
  }
}

void QLearner::accept_candidate(UpdateOutcome* out) {
  if (!h_.allFinite()) {
    out->status = UpdateStatus::kNonFinite;
    return;
  }
  unpack(h_.head(nf_), H_candidate_);
  lu_.compute(H_candidate_.bottomRightCorner(ma_, ma_));
  if (!lu_.isInvertible()) {
    out->status = UpdateStatus::kSingularHuu;
    return;
  }
  llt_.compute(H_candidate_.bottomRightCorner(ma_, ma_));
  out->H_uu_positive_definite = llt_.info() == Eigen::Success;
  if (options_.estimator == Estimator::kAllData && !out->H_uu_positive_definite) {
    out->status = UpdateStatus::kIndefiniteHuu;
    return;
  }
  if (nc_ > nf_) c_ = h_(nf_);
  H_.swap(H_candidate_);
  derive_gain();
  out->status = UpdateStatus::kAccepted;
}

// All-data estimator (README, "Learning under measurement noise"). With measured X = x + ν,
// white ν, the per-sample Bellman equation holds up to an error that is a sum of products of
// ν_k or ν_{k+1} with signals of time k (and the constants E[νᵀQ1ν], E[ν νᵀ], which the
// constant feature absorbs). ψ_k built from X_{k−1} and the excitation is independent of
// ν_k and ν_{k+1}, so E[ψ_k · error] = 0 and Σ ψ (regressor)ᵀ h = Σ ψ target is consistent;
// least squares (ψ = regressor) is not: the noise in the regressor biases it.
UpdateOutcome QLearner::observe_all_data(const Eigen::Ref<const Eigen::VectorXd>& X,
                                         const Eigen::Ref<const Eigen::VectorXd>& u_a,
                                         double cost,
                                         const Eigen::Ref<const Eigen::VectorXd>& X_next) {
  Z_.head(nx_) = X;
  Z_.tail(ma_) = u_a;
  features(Z_, phi_);
  features(X_next, phix_);
  bool usable = std::isfinite(cost) && Z_.allFinite() && phix_.allFinite();
  if (options_.instrument == Instrument::kNone) {
    psi_.head(nf_) = phi_;
  } else {
    // A trajectory continues where X is the previous X' (bitwise: the runner hands the same
    // vector on); after a reset there is no lagged measurement and the sample is left out.
    usable = usable && chained_ && (X.array() == X_next_prev_.array()).all();
    if (usable) {
      // u_a + K X is the excitation (the input the policy did not choose from X); adding
      // −K X_{k−1} makes W resemble Z without the noise of X_k.
      W_.head(nx_) = X_prev_;
      if (options_.instrument == Instrument::kLagged) {
        Zn_.head(nx_) = X - X_prev_;
        W_.tail(ma_) = u_a;
        W_.tail(ma_).noalias() += K_ * Zn_.head(nx_);
      } else {
        W_.segment(nx_, ma_) = U_prev_;
        W_.tail(ma_) = u_a;
        W_.tail(ma_).noalias() += K_ * X;  // the excitation e_k
      }
      features(W_, psi_.head(nq_ - 1));
    }
  }
  psi_(nq_ - 1) = 1.0;
  X_prev_ = X;
  U_prev_ = u_a;
  X_next_prev_ = X_next;
  chained_ = X.allFinite() && X_next.allFinite();
  if (usable && sqrt_form()) {
    auto row = rowbuf_.row(buffered_);
    row.head(nf_) = phi_.transpose();
    row(nf_) = 1.0;
    row.segment(nc_, nfx_) = phix_.transpose();
    row(nsq_ - 1) = cost;
    ++samples_;
    if (++buffered_ == kFoldRows) fold_rows();
  } else if (usable) {
    // Buffered, added to the sums kFoldRows at a time (add_instrument_rows).
    ivbuf_psi_.col(buffered_) = psi_;
    auto y = ivbuf_y_.col(buffered_);
    y.head(nf_) = phi_;
    y(nf_) = 1.0;
    y.segment(nc_, nfx_) = phix_;
    y(nc_ + nfx_) = cost;
    ++samples_;
    if (++buffered_ == kFoldRows) add_instrument_rows();
  }
  if (!update_due()) return {};
  return solve_all_data();
}

namespace {
// The columns of the first b rows of `buf` (Rows = b, or Eigen::Dynamic) as vectors.
template <int Rows>
using FoldColumn = Eigen::Map<Eigen::Matrix<double, Rows, 1>>;

// The Householder reflection that zeroes b (‖b‖² = xb2 > 0) against the diagonal entry x0:
// β = −sign(x0)·‖[x0; b]‖, v0 = x0 − β, τ = −v0/β (fold_rows has the derivation).
struct Reflection {
  double beta, v0, tau;
};
inline Reflection reflection(double x0, double xb2) {
  const double norm = std::sqrt(x0 * x0 + xb2);
  const double beta = x0 >= 0.0 ? -norm : norm;
  const double v0 = x0 - beta;
  return {beta, v0, -v0 / beta};
}

// A partial block (the rows buffered when a solve comes before the buffer is full).
void fold_householder(Eigen::MatrixXd& R, Eigen::MatrixXd& buf, Eigen::Index b,
                      Eigen::VectorXd& u_store) {
  const Eigen::Index N = R.cols(), ld = buf.rows();
  FoldColumn<Eigen::Dynamic> u(u_store.data(), b);
  for (Eigen::Index j = 0; j < N; ++j) {
    FoldColumn<Eigen::Dynamic> bj(buf.data() + j * ld, b);
    const double xb2 = bj.squaredNorm();
    if (xb2 == 0.0) continue;
    const auto [beta, v0, tau] = reflection(R(j, j), xb2);
    u = bj / v0;
    R(j, j) = beta;
    bj.setZero();
    for (Eigen::Index k = j + 1; k < N; ++k) {
      FoldColumn<Eigen::Dynamic> bk(buf.data() + k * ld, b);
      const double w = tau * (R(j, k) + u.dot(bk));
      R(j, k) -= w;
      bk -= w * u;
    }
  }
}

// The AVX2 build of the full-block fold, chosen at run time: GCC or Clang on x86-64 when the
// translation unit itself is not built for AVX2 already (as lib/interval's enclosure loop).
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(__AVX2__)
#define SCL_AGENT_AVX2_DISPATCH 1
#else
#define SCL_AGENT_AVX2_DISPATCH 0
#endif

// The fold of a full block of Rows buffered rows (Rows a multiple of 4; column-major, leading
// dimension ld) into R (N x N, column-major): the reflections of fold_householder, with every
// sum over the rows taken in four interleaved lanes (lane l adds the rows i ≡ l mod 4 in order)
// and finished as (s0 + s1) + (s2 + s3), and every update elementwise (a product, then a
// difference: no fused multiply-add). The SSE2 build (two registers of two lanes) and the AVX2
// build (one register of four) thus do the same operations on every entry and give bitwise the
// same R; which one runs depends only on the CPU.
#if defined(__x86_64__)
template <int Rows>
inline __attribute__((always_inline)) double lanes_dot_sse2(const double* a, const double* b) {
  __m128d lo = _mm_setzero_pd(), hi = _mm_setzero_pd();
  for (int i = 0; i < Rows; i += 4) {
    lo = _mm_add_pd(lo, _mm_mul_pd(_mm_loadu_pd(a + i), _mm_loadu_pd(b + i)));
    hi = _mm_add_pd(hi, _mm_mul_pd(_mm_loadu_pd(a + i + 2), _mm_loadu_pd(b + i + 2)));
  }
  alignas(16) double l[2], h[2];
  _mm_store_pd(l, lo);
  _mm_store_pd(h, hi);
  return (l[0] + l[1]) + (h[0] + h[1]);
}

template <int Rows>
void fold_block_default(double* R, Eigen::Index N, double* buf, Eigen::Index ld, double* u) {
  static_assert(Rows % 4 == 0, "four lanes");
  for (Eigen::Index j = 0; j < N; ++j) {
    double* bj = buf + j * ld;
    const double xb2 = lanes_dot_sse2<Rows>(bj, bj);
    if (xb2 == 0.0) continue;
    double& rjj = R[j + j * N];
    const auto [beta, v0, tau] = reflection(rjj, xb2);
    const __m128d v0v = _mm_set1_pd(v0);
    for (int i = 0; i < Rows; i += 2) {
      _mm_storeu_pd(u + i, _mm_div_pd(_mm_loadu_pd(bj + i), v0v));
      _mm_storeu_pd(bj + i, _mm_setzero_pd());
    }
    rjj = beta;
    for (Eigen::Index k = j + 1; k < N; ++k) {
      double* bk = buf + k * ld;
      double& rjk = R[j + k * N];
      const double w = tau * (rjk + lanes_dot_sse2<Rows>(u, bk));
      rjk -= w;
      const __m128d wv = _mm_set1_pd(w);
      for (int i = 0; i < Rows; i += 2)
        _mm_storeu_pd(bk + i, _mm_sub_pd(_mm_loadu_pd(bk + i), _mm_mul_pd(wv, _mm_loadu_pd(u + i))));
    }
  }
}
#else
template <int Rows>
void fold_block_default(double* R, Eigen::Index N, double* buf, Eigen::Index ld, double* u) {
  static_assert(Rows % 4 == 0, "four lanes");
  const auto dot = [](const double* a, const double* b) {
    double s[4] = {0.0, 0.0, 0.0, 0.0};
    for (int i = 0; i < Rows; i += 4)
      for (int l = 0; l < 4; ++l) s[l] += a[i + l] * b[i + l];
    return (s[0] + s[1]) + (s[2] + s[3]);
  };
  for (Eigen::Index j = 0; j < N; ++j) {
    double* bj = buf + j * ld;
    const double xb2 = dot(bj, bj);
    if (xb2 == 0.0) continue;
    double& rjj = R[j + j * N];
    const auto [beta, v0, tau] = reflection(rjj, xb2);
    for (int i = 0; i < Rows; ++i) {
      u[i] = bj[i] / v0;
      bj[i] = 0.0;
    }
    rjj = beta;
    for (Eigen::Index k = j + 1; k < N; ++k) {
      double* bk = buf + k * ld;
      double& rjk = R[j + k * N];
      const double w = tau * (rjk + dot(u, bk));
      rjk -= w;
      for (int i = 0; i < Rows; ++i) bk[i] -= w * u[i];
    }
  }
}
#endif

#if SCL_AGENT_AVX2_DISPATCH
// The AVX2 build: the four lanes in one register, the reflection vector u held in registers
// across the columns k (Rows / 4 of them). Measured on a 32 x 185 block: 1.8x the SSE2 build.
__attribute__((target("avx2"))) inline double finish_lanes(__m256d s) {
  alignas(32) double l[4];
  _mm256_store_pd(l, s);
  return (l[0] + l[1]) + (l[2] + l[3]);
}

template <int Rows>
__attribute__((target("avx2"))) void fold_block_avx2(double* R, Eigen::Index N, double* buf,
                                                     Eigen::Index ld, double* u) {
  static_assert(Rows % 4 == 0, "four lanes");
  constexpr int kChunks = Rows / 4;
  for (Eigen::Index j = 0; j < N; ++j) {
    double* bj = buf + j * ld;
    __m256d sq = _mm256_setzero_pd();
    for (int c = 0; c < kChunks; ++c) {
      const __m256d x = _mm256_loadu_pd(bj + 4 * c);
      sq = _mm256_add_pd(sq, _mm256_mul_pd(x, x));
    }
    const double xb2 = finish_lanes(sq);
    if (xb2 == 0.0) continue;
    double& rjj = R[j + j * N];
    const auto [beta, v0, tau] = reflection(rjj, xb2);
    const __m256d v0v = _mm256_set1_pd(v0);
    __m256d uv[kChunks];
    for (int c = 0; c < kChunks; ++c) {
      uv[c] = _mm256_div_pd(_mm256_loadu_pd(bj + 4 * c), v0v);
      _mm256_storeu_pd(u + 4 * c, uv[c]);
      _mm256_storeu_pd(bj + 4 * c, _mm256_setzero_pd());
    }
    rjj = beta;
    for (Eigen::Index k = j + 1; k < N; ++k) {
      double* bk = buf + k * ld;
      double& rjk = R[j + k * N];
      __m256d s = _mm256_setzero_pd();
      for (int c = 0; c < kChunks; ++c)
        s = _mm256_add_pd(s, _mm256_mul_pd(uv[c], _mm256_loadu_pd(bk + 4 * c)));
      const double w = tau * (rjk + finish_lanes(s));
      rjk -= w;
      const __m256d wv = _mm256_set1_pd(w);
      for (int c = 0; c < kChunks; ++c)
        _mm256_storeu_pd(bk + 4 * c,
                         _mm256_sub_pd(_mm256_loadu_pd(bk + 4 * c), _mm256_mul_pd(wv, uv[c])));
    }
  }
}
#endif

template <int Rows>
void fold_block(Eigen::MatrixXd& R, Eigen::MatrixXd& buf, Eigen::VectorXd& u, bool wide) {
  assert(R.rows() == R.cols() && buf.rows() == Rows && u.size() == Rows);
#if SCL_AGENT_AVX2_DISPATCH
  if (wide) return fold_block_avx2<Rows>(R.data(), R.cols(), buf.data(), buf.rows(), u.data());
#else
  (void)wide;
#endif
  fold_block_default<Rows>(R.data(), R.cols(), buf.data(), buf.rows(), u.data());
}
}  // namespace

bool QLearner::avx2_available() {
#if SCL_AGENT_AVX2_DISPATCH
  return cpu_has_avx2();
#else
  return false;
#endif
}

// Householder reflections that zero the buffered rows B against R's diagonal, column by column
// (the QR factorisation of [R; B] that keeps R's triangle): for column j, x = [R_jj; B_:j],
// β = −sign(R_jj)‖x‖, u = [1; B_:j/(R_jj − β)], τ = (β − R_jj)/β, applied to the columns
// k > j of [R_j,:; B]. 2·rows·N² flops; R stays an exact square root of the statistics up to
// rounding of the order of the data's (backward stable), whatever their rank.
void QLearner::fold_rows() {
  const Eigen::Index b = buffered_;
  if (b == 0) return;
  buffered_ = 0;
  auto B = rowbuf_.topRows(b);
  if (options_.forgetting < 1.0) {
    // The statistics are multiplied by λ per sample: R by λ^(b/2), row i by λ^((b−1−i)/2).
    Rf_ *= std::pow(options_.forgetting, 0.5 * static_cast<double>(b));
    for (Eigen::Index i = 0; i < b; ++i)
      B.row(i) *= std::pow(options_.forgetting, 0.5 * static_cast<double>(b - 1 - i));
  }
  // A full buffer with the row count fixed at compile time (unrolled, vectorised dot products
  // and updates of its columns; the AVX2 build where the CPU has it, bitwise the same result); a
  // partial one (before a solve) with a dynamic count.
  if (b == kFoldRows)
    fold_block<kFoldRows>(Rf_, rowbuf_, fold_u_, wide_);
  else
    fold_householder(Rf_, rowbuf_, b, fold_u_);
}

namespace {
// acc(i, j) for i in [i0(j), rows), j < cols: for each buffered row k = 0 … b−1 in order,
// acc ← acc·λ (with forgetting) then acc ← acc + x_k(i)·y_k(j): per entry the operations of
// adding the rows one at a time (A *= λ; A += x yᵀ; Eigen's outer product and rank update also
// form the product x_i·y_j and add it), so the sums are bitwise those of the per-row updates,
// while each entry is loaded and stored once per block instead of once per row. Elementwise,
// so any vector width gives the same result: the AVX2 build is chosen at run time.
template <bool Forget>
inline __attribute__((always_inline)) void add_outer_column(
    double* __restrict a, Eigen::Index j, Eigen::Index i, Eigen::Index rows,
    const double* __restrict X, Eigen::Index ldx, const double* __restrict Y, Eigen::Index ldy,
    Eigen::Index b, double lambda) {
  for (; i < rows; ++i) {
    double acc = a[i];
    for (Eigen::Index k = 0; k < b; ++k) {
      if (Forget) acc *= lambda;
      acc += X[i + k * ldx] * Y[j + k * ldy];
    }
    a[i] = acc;
  }
}

// Four columns at a time in blocks of 8 rows: 32 independent sums in registers (one column's
// 8 rows alone are two chains of b dependent additions, bound by their latency).
template <bool Lower, bool Forget>
inline __attribute__((always_inline)) void add_outer_rows_body(
    double* __restrict A, Eigen::Index lda, Eigen::Index rows, Eigen::Index cols,
    const double* __restrict X, Eigen::Index ldx, const double* __restrict Y, Eigen::Index ldy,
    Eigen::Index b, double lambda) {
  constexpr Eigen::Index kBlock = 8;
  constexpr Eigen::Index kCols = 4;
  Eigen::Index j0 = 0;
  for (; j0 + kCols <= cols; j0 += kCols) {
    Eigen::Index i = 0;
    if (Lower) {  // the diagonal block, entry by entry (i >= j)
      for (Eigen::Index j = j0; j < j0 + kCols; ++j)
        add_outer_column<Forget>(A + j * lda, j, j, std::min(rows, j0 + kCols), X, ldx, Y,
                                        ldy, b, lambda);
      i = j0 + kCols;
    }
    for (; i + kBlock <= rows; i += kBlock) {
      double acc[kCols][kBlock];
      for (Eigen::Index q = 0; q < kCols; ++q)
        for (Eigen::Index t = 0; t < kBlock; ++t) acc[q][t] = A[i + t + (j0 + q) * lda];
      for (Eigen::Index k = 0; k < b; ++k) {
        const double* x = X + i + k * ldx;
        const double* y = Y + j0 + k * ldy;
        for (Eigen::Index q = 0; q < kCols; ++q) {
          const double yq = y[q];
          for (Eigen::Index t = 0; t < kBlock; ++t) {
            if (Forget) acc[q][t] *= lambda;
            acc[q][t] += x[t] * yq;
          }
        }
      }
      for (Eigen::Index q = 0; q < kCols; ++q)
        for (Eigen::Index t = 0; t < kBlock; ++t) A[i + t + (j0 + q) * lda] = acc[q][t];
    }
    for (Eigen::Index q = 0; q < kCols; ++q)
      add_outer_column<Forget>(A + (j0 + q) * lda, j0 + q, i, rows, X, ldx, Y, ldy, b,
                                      lambda);
  }
  for (Eigen::Index j = j0; j < cols; ++j) {
    double* a = A + j * lda;
    const Eigen::Index i0 = Lower ? j : 0;
    Eigen::Index i = i0;
    for (; i + kBlock <= rows; i += kBlock) {
      double acc[kBlock];
      for (Eigen::Index t = 0; t < kBlock; ++t) acc[t] = a[i + t];
      for (Eigen::Index k = 0; k < b; ++k) {
        const double y = Y[j + k * ldy];
        const double* x = X + i + k * ldx;
        for (Eigen::Index t = 0; t < kBlock; ++t) {
          if (Forget) acc[t] *= lambda;
          acc[t] += x[t] * y;
        }
      }
      for (Eigen::Index t = 0; t < kBlock; ++t) a[i + t] = acc[t];
    }
    add_outer_column<Forget>(a, j, i, rows, X, ldx, Y, ldy, b, lambda);
  }
}

template <bool Lower, bool Forget>
void add_outer_rows_default(double* A, Eigen::Index lda, Eigen::Index rows, Eigen::Index cols,
                            const double* X, Eigen::Index ldx, const double* Y, Eigen::Index ldy,
                            Eigen::Index b, double lambda) {
  add_outer_rows_body<Lower, Forget>(A, lda, rows, cols, X, ldx, Y, ldy, b, lambda);
}

#if SCL_AGENT_AVX2_DISPATCH
template <bool Lower, bool Forget>
__attribute__((target("avx2"))) void add_outer_rows_avx2(
    double* A, Eigen::Index lda, Eigen::Index rows, Eigen::Index cols, const double* X,
    Eigen::Index ldx, const double* Y, Eigen::Index ldy, Eigen::Index b, double lambda) {
  add_outer_rows_body<Lower, Forget>(A, lda, rows, cols, X, ldx, Y, ldy, b, lambda);
}
#endif

/// A (rows x cols, leading dimension lda; or its lower triangle) += the b buffered rows' x yᵀ
/// (x the columns of X, y of Y), with forgetting λ per row.
template <bool Lower>
void add_outer_rows(double* A, Eigen::Index lda, Eigen::Index rows, Eigen::Index cols,
                    const Eigen::MatrixXd& X, const double* Y, Eigen::Index ldy, Eigen::Index b,
                    double lambda, bool wide) {
  const bool forget = lambda < 1.0;
  const double* x = X.data();
  const Eigen::Index ldx = X.rows();
#if SCL_AGENT_AVX2_DISPATCH
  if (wide) {
    if (forget)
      return add_outer_rows_avx2<Lower, true>(A, lda, rows, cols, x, ldx, Y, ldy, b, lambda);
    return add_outer_rows_avx2<Lower, false>(A, lda, rows, cols, x, ldx, Y, ldy, b, lambda);
  }
#else
  (void)wide;
#endif
  if (forget)
    return add_outer_rows_default<Lower, true>(A, lda, rows, cols, x, ldx, Y, ldy, b, lambda);
  add_outer_rows_default<Lower, false>(A, lda, rows, cols, x, ldx, Y, ldy, b, lambda);
}
}  // namespace

void QLearner::add_instrument_rows() {
  const Eigen::Index b = buffered_;
  if (b == 0) return;
  buffered_ = 0;
  const double lambda = options_.forgetting;
  const double* Y = ivbuf_y_.data();
  const Eigen::Index ldy = ivbuf_y_.rows();
  // The sums in the order of the per-row updates they replace: Spp, A1, A2, bc, psi_sq; each
  // entry's rows in time order (the sums do not depend on one another).
  if (Spp_.size() > 0)
    add_outer_rows<true>(Spp_.data(), nq_, nq_, nq_, ivbuf_psi_, ivbuf_psi_.data(), nq_, b,
                         lambda, wide_);
  add_outer_rows<false>(A1_.data(), nq_, nq_, nc_, ivbuf_psi_, Y, ldy, b, lambda, wide_);
  add_outer_rows<false>(A2_.data(), nq_, nq_, nfx_, ivbuf_psi_, Y + nc_, ldy, b, lambda, wide_);
  add_outer_rows<false>(bc_.data(), nq_, nq_, 1, ivbuf_psi_, Y + nc_ + nfx_, ldy, b, lambda,
                        wide_);
  for (Eigen::Index i = 0; i < nq_; ++i) {
    double acc = psi_sq_(i);
    for (Eigen::Index k = 0; k < b; ++k) {
      if (lambda < 1.0) acc *= lambda;
      const double x = ivbuf_psi_(i, k);
      acc += x * x;
    }
    psi_sq_(i) = acc;
  }
}

// The relative residual of the VI regression at the kernel the update started from (g_ holds
// its target features): with v = [γ c e_c; γ g; 1], R v = [rhs; γ R22 g + r23; r33], where rhs is
// the part the kernel fits and the rest the residual no kernel removes (full rank), so
// ‖residual‖/‖target‖ = ‖R v below nc‖ / ‖R v‖. Noise-free data of an LTI plant satisfy the
// Bellman equation of a quadratic Q exactly: the residual is rounding (measured ≤ 1e-11 on the
// generated plants); σ = 1e-3 measurement noise gives 1e-4 and more.
bool QLearner::consistent_data(double c_start) {
  sweep_lower_.noalias() = Rf_.block(nc_, nc_, nfx_, nfx_).triangularView<Eigen::Upper>() * g_;
  sweep_lower_ *= gamma_;
  sweep_lower_ += Rf_.col(nsq_ - 1).segment(nc_, nfx_);
  const double r33 = Rf_(nsq_ - 1, nsq_ - 1);
  const double lower2 = sweep_lower_.squaredNorm() + r33 * r33;
  sys_rhs_ = Rf_.col(nsq_ - 1).head(nc_);
  sys_rhs_.noalias() += gamma_ * (Rf_.block(0, nc_, nc_, nfx_) * g_);
  sys_rhs_ += (gamma_ * c_start) * Rf_.col(nf_).head(nc_);
  const double total2 = lower2 + sys_rhs_.squaredNorm();
  return total2 > 0.0 && lower2 <= kConsistentResidual * kConsistentResidual * total2;
}

void QLearner::target_kernel_features() {
  // SᵀHS = H_XX − H_Xu K − Kᵀ H_uX + Kᵀ H_uu K, from HS = H S.
  HS_ = H_.leftCols(nx_);
  HS_.noalias() -= H_.rightCols(ma_) * K_;
  SHS_ = HS_.topRows(nx_);
  SHS_.noalias() -= K_.transpose() * HS_.bottomRows(ma_);
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < nx_; ++i)
    for (Eigen::Index j = i; j < nx_; ++j) g_(k++) = SHS_(i, j);
}

// 2SLS: the normal equations of min ‖Σψ(regressor)ᵀ h − Σψ target‖ weighted by (Σψψᵀ)⁻¹ are
// the least squares of the rows whitened by L⁻¹, L Lᵀ = Σψψᵀ (in the row-equilibrated
// coordinates, plus εI: any positive definite weight keeps the estimator consistent; ε keeps
// the factor defined where instruments are dependent, e.g. r_1², r_2² and the constant).
// ε of the 2SLS weight, relative to the equilibrated Σψψᵀ (unit diagonal). Measured on
// configs/msd/curriculum_noise.yaml, 10 seeds, stage-3 median gain error at 50 / 800 s per stage:
// ε = 1e-8: 0.29 (20 seeds) / 0.034 with one of 10 runs diverging at 800 s (the weight's 1e4 amplification
// of rounding in the reference-invariant direction flips the regressor's numerical rank between
// 66 and 67); 1e-6: 0.19 / 0.040; 1e-4: 0.18 / 0.037; 1e-3: 0.19 / 0.042; 1e-2: 0.20 / 0.049.
constexpr double kTwoStageRidge = 1e-4;

bool QLearner::whiten_rows(bool factorise) {
  if (factorise) {
    // Spp_ holds its lower triangle (rankUpdate), which is all LLT reads.
    Wm_ = Spp_;
    Wm_.array().colwise() *= row_scale_.array();
    Wm_.array().rowwise() *= row_scale_.transpose().array();
    Wm_.diagonal().array() += kTwoStageRidge;
    llt_w_.compute(Wm_);
    if (llt_w_.info() != Eigen::Success) return false;
  }
  // One column at a time: the blocked matrix solve would take its workspace from the heap.
  for (Eigen::Index j = 0; j < nc_; ++j)
    llt_w_.matrixL().solveInPlace(sys_.col(j));
  return true;
}

void QLearner::whiten_rhs() { llt_w_.matrixL().solveInPlace(sys_rhs_); }

UpdateOutcome QLearner::solve_all_data() {
  UpdateOutcome out;
  if (samples_ == 0) {
    out.status = UpdateStatus::kRankDeficient;
    return out;
  }
  if (sqrt_form()) fold_rows();
  else add_instrument_rows();
  // The statistics the equations are built from: for least squares R's blocks (R11, R12, r13),
  // for the instrumental variants the cross products with the instruments.
  const bool sq = sqrt_form();
  const Eigen::Ref<const Eigen::MatrixXd> A1 = sq ? Rf_.topLeftCorner(nc_, nc_) : A1_.topLeftCorner(nq_, nc_);
  const Eigen::Ref<const Eigen::MatrixXd> A2 = sq ? Rf_.block(0, nc_, nc_, nfx_) : A2_.topLeftCorner(nq_, nfx_);
  const Eigen::Map<const Eigen::VectorXd> bc(sq ? Rf_.col(nsq_ - 1).data() : bc_.data(), nq_);
  if (!A1.allFinite() || !A2.allFinite() || !bc.allFinite()) {
    out.status = UpdateStatus::kNonFinite;
    return out;
  }
  // An update is all its sweeps or none: a failing sweep restores the kernel it started from.
  H_saved_ = H_;
  K_saved_ = K_;
  const double c_saved = c_;
  const auto restore = [&] {
    H_ = H_saved_;
    K_ = K_saved_;
    c_ = c_saved;
  };
  int sweeps = max_sweeps_;
  for (int sweep = 0; sweep < sweeps; ++sweep) {
    const bool vi = options_.algorithm == Algorithm::kValueIteration;
    // VI keeps the matrix A1 across sweeps (only the target changes); PI's depends on K.
    const bool factorise = sweep == 0 || !vi;
    if (factorise) {
      sys_ = A1;
      if (!vi) {
        // φ(Z') = M φ_x(X') for Z' = S X', S = [I; −K]:
        // M_(ab),(ij) = c_ab (S_ai S_bj + S_aj S_bi) / 2 (i < j), c_ab S_ai S_bi (i = j),
        // with c_ab = 2 off the diagonal, as in features(). Mpi_ holds Mᵀ.
        const auto S = [&](Eigen::Index a, Eigen::Index i) {
          return a < nx_ ? (a == i ? 1.0 : 0.0) : -K_(a - nx_, i);
        };
        Eigen::Index ab = 0;
        for (Eigen::Index a = 0; a < d_; ++a)
          for (Eigen::Index b = a; b < d_; ++b, ++ab) {
            const double c = a == b ? 1.0 : 2.0;
            Eigen::Index ij = 0;
            for (Eigen::Index i = 0; i < nx_; ++i)
              for (Eigen::Index j = i; j < nx_; ++j, ++ij)
                Mpi_(ij, ab) = i == j ? c * S(a, i) * S(b, i)
                                      : 0.5 * c * (S(a, i) * S(b, j) + S(a, j) * S(b, i));
          }
        for (Eigen::Index f = 0; f < nf_; ++f) G_.col(f).noalias() = A2 * Mpi_.col(f);
        sys_.leftCols(nf_) -= gamma_ * G_;
        sys_.col(nf_) *= 1.0 - gamma_;
      }
      // Rows by the instrument's scale (2SLS: whitened by its weight), columns by the scaled
      // matrix's norms, so the rank decision and the condition estimate do not depend on the
      // signals' units.
      // (R's rows are already in the data's units: no row scaling.)
      for (Eigen::Index i = 0; i < nq_; ++i)
        row_scale_(i) = !sq && psi_sq_(i) > 0.0 ? 1.0 / std::sqrt(psi_sq_(i)) : 1.0;
      if (!sq) sys_ = row_scale_.asDiagonal() * sys_;
      if (Spp_.size() > 0 && !whiten_rows(sweep == 0)) {
        out.status = UpdateStatus::kNonFinite;
        restore();
        return out;
      }
      for (Eigen::Index j = 0; j < nc_; ++j) {
        const double s = sys_.col(j).norm();
        scale_(j) = s > 0.0 ? 1.0 / s : 1.0;
      }
      sys_ = sys_ * scale_.asDiagonal();
      qr_sq_.setThreshold(1e-11);
      qr_sq_.compute(sys_);
    }
    if (!admissible(qr_sq_, &out)) {
      restore();
      return out;
    }
    const Eigen::Index rank = out.rank;
    // Several VI sweeps: a sweep is affine in g (the packed SᵀH_jS). The least-norm change below
    // gives h_{j+1} = D (N Nᵀ D⁻¹ h_0 + A⁺ W (bc + γ c_j A1_:,c + γ A2 g_j)), with A the
    // equilibrated system, A⁺ its least-norm solve, W the row scaling (and whitening), N an
    // orthonormal basis of A's null space (empty at full rank) and h_0 the kernel the update
    // starts from. So h_{j+1} = h0 + γ c_j hc + γ M g_j with h0, hc and M solved once per update
    // (nfx + 2 solves); each sweep is then one nc x nfx product. The same arithmetic as the
    // one-sweep path up to rounding.
    const bool affine = vi && max_sweeps_ > 1;
    if (affine) {
      if (sweep == 0) {
        const auto solved = [&](const auto& column, Eigen::Ref<Eigen::VectorXd> into) {
          sys_rhs_ = column;
          if (!sq) sys_rhs_.array() *= row_scale_.array();
          if (Spp_.size() > 0) whiten_rhs();
          solve_least_squares(qr_sq_, sys_rhs_);
          if (rank < nc_) remove_null_space_component(qr_sq_, rank);
          into = h_.cwiseProduct(scale_);
        };
        for (Eigen::Index f = 0; f < nfx_; ++f) solved(A2.col(f), sweep_M_.col(f));
        solved(A1.col(nf_), sweep_hc_);
        if (rank < nc_) {
          // The start kernel's null-space component, which no sweep changes.
          scaled_previous_kernel();
          h_ = h_prev_;
          remove_null_space_component(qr_sq_, rank);
          sweep_h0_ = (h_prev_ - h_).cwiseProduct(scale_);
          solved(bc, h_prev_);  // h_prev_ as scratch
          sweep_h0_ += h_prev_;
        } else {
          solved(bc, sweep_h0_);
        }
      }
      target_kernel_features();
      h_ = sweep_h0_;
      h_ += (gamma_ * c_) * sweep_hc_;
      h_.noalias() += gamma_ * (sweep_M_ * g_);
    } else if (vi) {
      // VI target: c + γ (Z'ᵀ H_j Z' + c_j) summed against ψ.
      target_kernel_features();
      sys_rhs_ = bc;
      sys_rhs_.noalias() += gamma_ * (A2 * g_);
      sys_rhs_ += (gamma_ * c_) * A1.col(nf_);
    } else {
      sys_rhs_ = bc;
    }
    if (!affine) {
      if (!sq) sys_rhs_.array() *= row_scale_.array();
      if (Spp_.size() > 0) whiten_rhs();
      scaled_previous_kernel();
      sys_rhs_.noalias() -= sys_ * h_prev_;
      solve_least_squares(qr_sq_, sys_rhs_);  // zero change on the dependent columns
      // The change with the least norm instead: the basic solution depends on which column the
      // pivoting left last, and that choice changes from update to update. Along the reference
      // invariants (r_1² + r_2²/ω² = a² with the constant) VI would then walk and grow.
      if (rank < nc_) remove_null_space_component(qr_sq_, rank);
      h_ += h_prev_;
      h_.array() *= scale_.array();
    }
    accept_candidate(&out);
    if (!out.updated()) {
      restore();
      return out;
    }
    out.sweeps = sweep + 1;
    if (sweep == 0 && options_.sweeps == 0 && sweeps > 1 && sq && vi && !consistent_data(c_saved))
      sweeps = 1;
    // accept_candidate swapped the previous kernel into H_candidate_.
    if (vi && options_.sweep_tolerance > 0.0 &&
        (H_ - H_candidate_).norm() <= options_.sweep_tolerance * H_.norm())
      break;
  }
  return out;
}

}  // namespace scl::agent
