#include "safety/sherpa.hpp"

#include <algorithm>
#include <stdexcept>

#include "common/stopwatch.hpp"

namespace scl::safety {

Sherpa::Sherpa(const SherpaParams& params, std::uint64_t seed)
    : p_(params),
      rng_(seed),
      sss_(params.restricted, params.fss_lower, params.fss_upper, params.reach),
      visited_(params.closeness, params.delta, 14, 4, params.closeness_neighbours),
      prop_(params.noise_radius.size(), params.u_lower.size(), params.h_max,
            params.sets == SetRepresentation::kZonotope ? params.zonotope_order : 0),
      nx_(params.noise_radius.size()),
      m_(params.u_lower.size()) {
  if (p_.h_min < 1 || p_.h_max < p_.h_min) throw std::invalid_argument("sherpa: need 1 <= h_min <= h_max");
  if (p_.search_every < 1) throw std::invalid_argument("sherpa: need search_every >= 1");
  if (p_.sets == SetRepresentation::kZonotope && p_.zonotope_order < 1)
    throw std::invalid_argument("sherpa: need zonotope_order >= 1");
  if (p_.excitation_radius.size() != m_ || p_.excitation_mean.size() != m_ || p_.u_upper.size() != m_)
    throw std::invalid_argument("sherpa: one excitation bound and saturation limit per input");
  prop_.set_bounds(p_.u_lower, p_.u_upper);
  x0_mid_.resize(nx_);
  x0_rad_.resize(nx_);
  x1_mid_.resize(nx_);
  x1_rad_.resize(nx_);
  zero_u_ = Eigen::VectorXd::Zero(m_);
  e_mid_.resize(m_);
  e_rad_.resize(m_);
  u_try_.resize(m_);
  candidate_.resize(m_, nx_);
  K_proj_.resize(m_, nx_);
  plan_K_ = Eigen::MatrixXd::Zero(m_, nx_);
  found_K_ = Eigen::MatrixXd::Zero(m_, nx_);
  model_K_ = Eigen::MatrixXd::Zero(m_, nx_);
  store_.assign(static_cast<std::size_t>(std::max(1, p_.max_backups)), Eigen::MatrixXd::Zero(m_, nx_));
  // The excitation interval projected with a gain: the supervisor rows always carry theirs
  // (the supervisor is excited and not filtered); agent rows only with keep_excitation.
  e_mid_.setZero();
  e_rad_.setZero();
  std::vector<bool> agent(static_cast<std::size_t>(m_), false);
  for (int r : p_.agent_rows) agent[static_cast<std::size_t>(r)] = true;
  for (Eigen::Index i = 0; i < m_; ++i) {
    const bool carries = agent[static_cast<std::size_t>(i)] ? p_.keep_excitation : p_.include_supervisor;
    if (carries) {
      e_mid_(i) = p_.excitation_mean(i);
      e_rad_(i) = p_.excitation_radius(i);
    }
  }
}

void Sherpa::set_model(const interval::IntervalModel& model) {
  prop_.set_model(model);
  have_model_ = true;
}

void Sherpa::set_model_gain(const Eigen::Ref<const Eigen::MatrixXd>& K) {
  if (K.rows() != m_ || K.cols() != nx_) throw std::invalid_argument("sherpa: model gain must be m x (n+p)");
  if (!K.allFinite()) {
    have_model_gain_ = false;
    return;
  }
  model_K_ = K;
  have_model_gain_ = true;
}

void Sherpa::observe(const Eigen::Ref<const Eigen::VectorXd>& X_meas) {
  if (sss_.observe(X_meas)) visited_.add(X_meas);
}

int Sherpa::project(const Eigen::Ref<const Eigen::MatrixXd>& K, const Eigen::Ref<const Eigen::VectorXd>& mid,
                    const Eigen::Ref<const Eigen::VectorXd>& rad) {
  Stopwatch watch(profile_ != nullptr ? &profile_->propagation_seconds : nullptr);
  if (profile_ != nullptr) ++profile_->projections;
  int certified = 0;
  const auto visit = [&](int j, const Eigen::Ref<const Eigen::VectorXd>& c,
                         const Eigen::Ref<const Eigen::VectorXd>& r) {
    if (!sss_.contains(c, r)) return false;
    if (j >= p_.h_min && visited_.narrow(r) && visited_.close(c, r)) {
      certified = j;
      return false;
    }
    return true;
  };
  if (p_.sets == SetRepresentation::kZonotope)
    prop_.project_zonotope(K, e_mid_, e_rad_, mid, rad, p_.h_max, visit);
  else
    prop_.project(K, e_mid_, e_rad_, mid, rad, p_.h_max, visit);
  return certified;
}

bool Sherpa::certify_from(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad,
                          const Eigen::Ref<const Eigen::MatrixXd>& K_policy, int* tried) {
  // Candidates in order: the agent's gain, the stored backups, then perturbed or random ones.
  auto attempt = [&](const Eigen::MatrixXd& K, BackupSource source, int slot) {
    K_proj_ = K;
    if (!p_.include_supervisor)
      for (Eigen::Index i = 0; i < m_; ++i)
        if (std::find(p_.agent_rows.begin(), p_.agent_rows.end(), static_cast<int>(i)) == p_.agent_rows.end())
          K_proj_.row(i).setZero();
    ++*tried;
    const int h = project(K_proj_, mid, rad);
    if (h > 0) {
      found_K_ = K;
      found_steps_ = h;
      found_source_ = source;
      found_slot_ = slot;
      return true;
    }
    return false;
  };
  candidate_ = K_policy;
  if (attempt(candidate_, BackupSource::kAgentGain, -1)) return true;
  if (p_.model_backup && have_model_gain_ && *tried < p_.backup_tries) {
    // The model gain on the agent rows, the policy's (supervisor) rows elsewhere.
    candidate_ = K_policy;
    for (int r : p_.agent_rows) candidate_.row(r) = model_K_.row(r);
    if (attempt(candidate_, BackupSource::kModelGain, -1)) return true;
  }
  for (int s = 0; s < store_size_ && *tried < p_.backup_tries; ++s)
    if (attempt(store_[static_cast<std::size_t>(s)], BackupSource::kStored, s)) return true;
  while (*tried < p_.backup_tries) {
    const bool random = rng_.uniform() < p_.random_probability;
    const double spread = random ? 3.0 * p_.perturbation : p_.perturbation;
    candidate_ = K_policy;
    for (int r : p_.agent_rows)
      for (Eigen::Index c = 0; c < nx_; ++c) candidate_(r, c) *= rng_.uniform(1.0 - spread, 1.0 + spread);
    if (attempt(candidate_, random ? BackupSource::kRandom : BackupSource::kPerturbed, -1)) {
      found_slot_ = remember(candidate_);
      return true;
    }
  }
  return false;
}

int Sherpa::remember(const Eigen::Ref<const Eigen::MatrixXd>& K) {
  const int slot = store_next_;
  store_[static_cast<std::size_t>(slot)] = K;
  store_next_ = (store_next_ + 1) % static_cast<int>(store_.size());
  store_size_ = std::min(store_size_ + 1, static_cast<int>(store_.size()));
  return slot;
}

bool Sherpa::certify_action(const Eigen::Ref<const Eigen::VectorXd>& u, const Eigen::Ref<const Eigen::MatrixXd>& K_policy,
                            int* tried) {
  Stopwatch watch(profile_ != nullptr ? &profile_->search_seconds : nullptr);
  if (profile_ != nullptr) ++profile_->searches;
  {
    Stopwatch step_watch(profile_ != nullptr ? &profile_->propagation_seconds : nullptr);
    prop_.step(x0_mid_, x0_rad_, u, zero_u_, x1_mid_, x1_rad_);
  }
  if (!sss_.contains(x1_mid_, x1_rad_)) return false;
  return certify_from(x1_mid_, x1_rad_, K_policy, tried);
}

void Sherpa::apply_gain(const Eigen::Ref<const Eigen::MatrixXd>& K, const StepInput& in, Eigen::Ref<Eigen::VectorXd> u) const {
  for (int r : p_.agent_rows) {
    double v = -K.row(r).dot(in.X_meas);
    if (p_.keep_excitation) v += in.excitation(r);
    u(r) = std::min(p_.u_upper(r), std::max(p_.u_lower(r), v));
  }
}

void Sherpa::adopt_found(Decision* d) {
  plan_K_ = found_K_;
  plan_source_ = found_source_;
  plan_index_ = found_slot_;
  have_plan_gain_ = true;
  d->backup_source = found_source_;
  d->backup_index = found_slot_;
}

void Sherpa::last_resort_fallback(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u, Decision* d) const {
  // The last certified backup gain; before any certificate, the agent's own gain without its
  // excitation (a zero input would abandon a marginally stable plant).
  if (have_plan_gain_) {
    apply_gain(plan_K_, in, u);
    d->backup_source = plan_source_;
    d->backup_index = plan_index_;
  } else {
    apply_gain(in.K_policy, in, u);
    d->backup_source = BackupSource::kAgentGain;
  }
}

Decision Sherpa::filter(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u) {
  Decision d;
  if (!have_model_) return d;
  x0_mid_ = in.X_meas;
  if (p_.noise_in_initial) x0_rad_ = p_.noise_radius; else x0_rad_.setZero();

  // Following a backup: keep to it for its certified length.
  if (plan_steps_ > 0) {
    apply_gain(plan_K_, in, u);
    --plan_steps_;
    d.mode = Mode::kBackup;
    d.backup_steps_left = plan_steps_;
    d.backup_index = plan_index_;
    d.backup_source = plan_source_;
    return d;
  }
  // In a last-resort streak, search on every search_every-th step only.
  if (streak_ % p_.search_every != 0) {
    ++streak_;
    last_resort(in, u, &d);
    return d;
  }
  int tried = 0;
  // Approve: the agent's own action.
  if (certify_action(u, in.K_policy, &tried)) {
    streak_ = 0;
    adopt_found(&d);
    d.mode = Mode::kApprove;
    d.candidates_tried = tried;
    return d;
  }
  // Suggest: random actions within the bounds on the agent rows.
  for (int a = 0; a < p_.action_tries; ++a) {
    u_try_ = u;
    for (int r : p_.agent_rows) u_try_(r) = rng_.uniform(p_.u_lower(r), p_.u_upper(r));
    int t = 0;
    if (certify_action(u_try_, in.K_policy, &t)) {
      tried += t;
      u = u_try_;
      streak_ = 0;
      adopt_found(&d);
      d.mode = Mode::kSuggest;
      d.candidates_tried = tried;
      return d;
    }
    tried += t;
  }
  d.candidates_tried = tried;
  // Backup: the last certified backup, from this state, for its projected length.
  if (have_plan_gain_ && found_steps_ > 0) {
    apply_gain(plan_K_, in, u);
    plan_steps_ = found_steps_ - 1;
    found_steps_ = 0;  // a plan is followed once; afterwards only the last resort remains
    streak_ = 0;
    d.mode = Mode::kBackup;
    d.backup_steps_left = plan_steps_;
    d.backup_index = plan_index_;
    d.backup_source = plan_source_;
    return d;
  }
  ++streak_;
  last_resort(in, u, &d);
  return d;
}

void Sherpa::last_resort(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u, Decision* dp) const {
  Decision& d = *dp;
  d.mode = Mode::kLastResort;
  switch (p_.last_resort) {
    case LastResort::kBackupGain:
      last_resort_fallback(in, u, &d);
      break;
    case LastResort::kZeroInput:
      for (int r : p_.agent_rows) u(r) = std::min(p_.u_upper(r), std::max(p_.u_lower(r), 0.0));
      break;
    case LastResort::kPassThrough:
      break;
    case LastResort::kHeldPolicy:
      if (in.K_fallback != nullptr) apply_gain(*in.K_fallback, in, u); else apply_gain(in.K_policy, in, u);
      d.backup_source = BackupSource::kHeldPolicy;
      break;
    case LastResort::kModelGain:
      if (have_model_gain_) {
        apply_gain(model_K_, in, u);
        d.backup_source = BackupSource::kModelGain;
      } else {
        last_resort_fallback(in, u, &d);
      }
      break;
  }
  if (p_.excite_last_resort && !p_.keep_excitation && p_.last_resort != LastResort::kPassThrough)
    for (int r : p_.agent_rows) u(r) = std::min(p_.u_upper(r), std::max(p_.u_lower(r), u(r) + in.excitation(r)));
}

bool Sherpa::would_approve(const StepInput& in, const Eigen::Ref<const Eigen::VectorXd>& u) {
  if (!have_model_) return false;
  Stopwatch watch(profile_ != nullptr ? &profile_->search_seconds : nullptr);
  if (profile_ != nullptr) ++profile_->searches;
  x0_mid_ = in.X_meas;
  if (p_.noise_in_initial) x0_rad_ = p_.noise_radius; else x0_rad_.setZero();
  {
    Stopwatch step_watch(profile_ != nullptr ? &profile_->propagation_seconds : nullptr);
    prop_.step(x0_mid_, x0_rad_, u, zero_u_, x1_mid_, x1_rad_);
  }
  if (!sss_.contains(x1_mid_, x1_rad_)) return false;
  K_proj_ = in.K_policy;
  if (!p_.include_supervisor)
    for (Eigen::Index i = 0; i < m_; ++i)
      if (std::find(p_.agent_rows.begin(), p_.agent_rows.end(), static_cast<int>(i)) == p_.agent_rows.end())
        K_proj_.row(i).setZero();
  return project(K_proj_, x1_mid_, x1_rad_) > 0;
}

}  // namespace scl::safety
