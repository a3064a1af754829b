#include "agent/q_learner.hpp"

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

QLearner::QLearner(const LearnerOptions& options, Eigen::Index nx, Eigen::Index ma, double gamma,
                   const Eigen::MatrixXd& H0)
    : options_(options),
      nx_(nx),
      ma_(ma),
      d_(nx + ma),
      nf_(feature_count(nx + ma)),
      nc_(nf_ + (options.constant_feature ? 1 : 0)),
      gamma_(gamma),
      // Sized here, not assigned later: LLT(size) leaves its info() unset, and copying that
      // enum is undefined behaviour (UBSan reports it).
      lu_(ma, ma),
      llt_(ma) {
  if (nx < 1 || ma < 1) throw std::invalid_argument("QLearner: empty state or input");
  if (H0.rows() != d_ || H0.cols() != d_) throw std::invalid_argument("QLearner: H0 must be d x d");
  if (!(options.sample_factor >= 1.0))
    throw std::invalid_argument("QLearner: sample_factor must be >= 1 (need as many samples as parameters)");
  rows_ = static_cast<Eigen::Index>(std::ceil(options.sample_factor * static_cast<double>(nc_)));
  Phi_.resize(rows_, nc_);
  b_.resize(rows_);
  Z_.resize(d_);
  Zn_.resize(d_);
  phi_.resize(nf_);
  phin_.resize(nf_);
  qr_ = Eigen::ColPivHouseholderQR<Eigen::MatrixXd>(rows_, nc_);
  scale_.resize(nc_);
  h_.resize(nc_);
  H_candidate_.resize(d_, d_);
  h_prev_.resize(nc_);
  rhs_.resize(rows_);
  HZn_.resize(d_);
  null_.resize(nc_, nc_);
  gain_rhs_.resize(ma_, nx_);
  for (Eigen::Index i = 0; i < d_; ++i)
    for (Eigen::Index j = i; j < d_; ++j) policy_feature_.push_back(i >= nx_ || j >= nx_);
  if (options.constant_feature) policy_feature_.push_back(false);
  K_ = Eigen::MatrixXd::Zero(ma_, nx_);
  H_ = H0;
  derive_gain();
}

bool QLearner::set_kernel(const Eigen::MatrixXd& H) {
  if (H.rows() != d_ || H.cols() != d_) throw std::invalid_argument("set_kernel: H must be d x d");
  H_ = H;
  return derive_gain();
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

void QLearner::solve_least_squares() {
  // ColPivHouseholderQR::_solve_impl: c = Qᵀ b over the nonzero pivots, R11 c' = c, then
  // scattered by the column permutation (zero on the dependent columns). Qᵀ b applies the
  // reflectors H_0, H_1, ... in turn, as HouseholderSequence does for a vector, but on a
  // fixed one-column block: Eigen's version, on a dynamic-column block, evaluates each
  // reflector's τv into a heap temporary. The arithmetic is the same.
  const Eigen::Index nz = qr_.nonzeroPivots();
  if (nz == 0) {
    h_.setZero();
    return;
  }
  const Eigen::MatrixXd& packed = qr_.matrixQR();
  double workspace = 0.0;
  for (Eigen::Index k = 0; k < nz; ++k)
    rhs_.tail(rows_ - k).applyHouseholderOnTheLeft(packed.col(k).tail(rows_ - k - 1),
                                                    qr_.hCoeffs()(k), &workspace);
  qr_.matrixQR().topLeftCorner(nz, nz).triangularView<Eigen::Upper>().solveInPlace(rhs_.head(nz));
  const auto& perm = qr_.colsPermutation().indices();
  for (Eigen::Index i = 0; i < nz; ++i) h_(perm(i)) = rhs_(i);
  for (Eigen::Index i = nz; i < nc_; ++i) h_(perm(i)) = 0.0;
}

UpdateOutcome QLearner::observe(const Eigen::Ref<const Eigen::VectorXd>& X,
                                const Eigen::Ref<const Eigen::VectorXd>& u_a, double cost,
                                const Eigen::Ref<const Eigen::VectorXd>& X_next) {
  if (!options_.learning) return {};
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
  const auto& R = qr_.matrixR();
  const Eigen::Index rank = qr_.rank();
  out.rank = rank;
  if (rank == 0) {
    out.status = UpdateStatus::kRankDeficient;
    return out;
  }
  out.condition = std::abs(R(0, 0)) / std::abs(R(rank - 1, rank - 1));
  if (!(out.condition <= options_.max_condition)) {
    out.status = UpdateStatus::kIllConditioned;
    return out;
  }
  // Previous kernel in the equilibrated coordinates; solve for the change from it, so entries
  // outside the identifiable subspace keep their previous values.
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < d_; ++i)
    for (Eigen::Index j = i; j < d_; ++j, ++k) h_prev_(k) = H_(i, j) / scale_(k);
  if (nc_ > nf_) h_prev_(nf_) = c_ / scale_(nf_);
  if (rank < nc_) {
    // Null space of R P' is P [−R11⁻¹ R12; I]; reject if it touches a policy feature.
    const Eigen::Index nn = nc_ - rank;
    // One triangular solve per null-space column: the blocked matrix solve would take its
    // workspace from the heap for large kernels.
    auto N_top = null_.topLeftCorner(rank, nn);
    N_top = -R.topRightCorner(rank, nn);
    for (Eigen::Index c = 0; c < nn; ++c)
      R.topLeftCorner(rank, rank).triangularView<Eigen::Upper>().solveInPlace(N_top.col(c));
    const auto& perm = qr_.colsPermutation().indices();
    for (Eigen::Index c = 0; c < nn; ++c) {
      const double norm = std::sqrt(N_top.col(c).squaredNorm() + 1.0);
      for (Eigen::Index i = 0; i < nc_; ++i) {
        const double v = i < rank ? N_top(i, c) : (i - rank == c ? 1.0 : 0.0);
        if (policy_feature_[static_cast<std::size_t>(perm(i))] && std::abs(v) > 1e-6 * norm) {
          out.status = UpdateStatus::kRankDeficient;
          return out;
        }
      }
    }
  }
  rhs_.noalias() = b_ - Phi_ * h_prev_;
  solve_least_squares();  // basic solution: zero change on the dependent columns
  h_ += h_prev_;
  h_.array() *= scale_.array();
  if (!h_.allFinite()) {
    out.status = UpdateStatus::kNonFinite;
    return out;
  }
  unpack(h_.head(nf_), H_candidate_);
  lu_.compute(H_candidate_.bottomRightCorner(ma_, ma_));
  if (!lu_.isInvertible()) {
    out.status = UpdateStatus::kSingularHuu;
    return out;
  }
  llt_.compute(H_candidate_.bottomRightCorner(ma_, ma_));
  out.H_uu_positive_definite = llt_.info() == Eigen::Success;
  if (nc_ > nf_) c_ = h_(nf_);
  H_.swap(H_candidate_);
  derive_gain();
  out.status = UpdateStatus::kAccepted;
  return out;
}

}  // namespace scl::agent
