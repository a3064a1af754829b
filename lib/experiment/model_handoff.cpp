#include "experiment/model_handoff.hpp"

#include <fmt/format.h>

#include <stdexcept>
#include <utility>

#include "common/stopwatch.hpp"

namespace scl::experiment {

ModelHandoff::ModelHandoff(const StageSpec& spec, const agent::LqtTask& task,
                           const Eigen::MatrixXd& supervisor_K, safety::SafetyFilter& filter,
                           std::function<void(bool)> model_solve)
    : filter_(filter),
      n_(task.n),
      p_(task.p),
      imodel_{Eigen::MatrixXd::Zero(task.n + task.p, task.n + task.p),
              Eigen::MatrixXd::Zero(task.n + task.p, task.n + task.p),
              Eigen::MatrixXd::Zero(task.n + task.p, task.m),
              Eigen::MatrixXd::Zero(task.n + task.p, task.m)},
      task_est_(task),
      supervisor_K_(supervisor_K),
      optimum_(task),
      radius_(task),
      K_ce_(task.m, task.n + task.p),
      model_solve_(std::move(model_solve)) {
  no_excitation_ = Eigen::VectorXd::Zero(task.m);
  const auto* sherpa = std::get_if<SherpaSpec>(&spec.safety);
  if (sherpa == nullptr && !spec.sysid.enabled &&
      spec.learner.algorithm != agent::Algorithm::kModelBased)
    return;
  identifier_ = sysid::make_identifier(spec.sysid.options, task.n, task.m, task.p, task.m);
  if (sherpa != nullptr) {
    model_backup_ = sherpa->model_backup;
    model_backup_every_ = sherpa->model_backup_every;
  }
  for (const char* mat : {"A", "B", "F"}) {
    const Eigen::Index rows = mat[0] == 'F' ? task.p : task.n;
    const Eigen::Index cols = mat[0] == 'A' ? task.n : (mat[0] == 'B' ? task.m : task.p);
    for (Eigen::Index i = 0; i < rows; ++i)
      for (Eigen::Index j = 0; j < cols; ++j) names_.push_back(fmt::format("{}[{},{}]", mat, i, j));
  }
}

ModelHandoff::Step ModelHandoff::observe(const Eigen::Ref<const Eigen::VectorXd>& y,
                                         const Eigen::Ref<const Eigen::VectorXd>& u,
                                         const Eigen::Ref<const Eigen::VectorXd>& y_next,
                                         const Eigen::Ref<const Eigen::VectorXd>& excitation,
                                         std::int64_t k) {
  Step step;
  const bool data = identifier_->observe(y.head(n_), u, y_next.head(n_), y.tail(p_),
                                         y_next.tail(p_), excitation);
  step.valid = data || have_prior_;
  if (!data || identifier_->updates() == seen_updates_) return step;
  seen_updates_ = identifier_->updates();
  step.new_model = true;
  Stopwatch watch(profile_ != nullptr ? &profile_->handoff_seconds : nullptr);
  if (profile_ != nullptr) ++profile_->handoffs;
  if (have_prior_) {
    if (intersect(prior_, prior_ends_, identifier_->model(), combined_) > 0) ++prior_conflicts_;
    hand_on(combined_);
  } else {
    hand_on(identifier_->model());
  }
  if (model_backup_ && (last_gain_step_ < 0 || k - last_gain_step_ >= model_backup_every_)) {
    last_gain_step_ = k;
    if (profile_ != nullptr) ++profile_->model_gains;
    offer_model_gain();
  }
  return step;
}

void ModelHandoff::set_prior(const sysid::UncertainModel& prior) {
  const sysid::UncertainModel& est = identifier_->model();
  if (prior.A.rows() != est.A.rows() || prior.A.cols() != est.A.cols() ||
      prior.B.cols() != est.B.cols() || prior.F.rows() != est.F.rows())
    throw std::invalid_argument("ModelHandoff::set_prior: sizes differ from the identifier's");
  prior_ = prior;
  prior_ends_ = prior_ends(prior);
  combined_ = prior;
  have_prior_ = true;
  hand_on(combined_);
  if (model_backup_) {
    last_gain_step_ = 0;
    offer_model_gain();
  }
}

void ModelHandoff::hand_on(const sysid::UncertainModel& est) {
  imodel_.Tc.topLeftCorner(n_, n_) = est.A;
  imodel_.Tc.bottomRightCorner(p_, p_) = est.F;
  imodel_.Tr.topLeftCorner(n_, n_) = est.dA;
  imodel_.Tr.bottomRightCorner(p_, p_) = est.dF;
  imodel_.Bc.topRows(n_) = est.B;
  imodel_.Br.topRows(n_) = est.dB;
  filter_.set_model(imodel_);
}

// Offered only if it stabilises the identified model: an unstable gain cannot certify anyway.
void ModelHandoff::offer_model_gain() {
  if (model_solve_) model_solve_(true);
  task_est_.T = imodel_.Tc;
  task_est_.B1 = imodel_.Bc;
  const agent::Optimum& ce = optimum_(task_est_, supervisor_K_);
  bool offered = false;
  if (ce.ok()) {
    agent::full_gain(task_est_, ce.K, supervisor_K_, K_ce_);
    radius_.set_plant(task_est_);
    if (K_ce_.allFinite() && radius_(K_ce_) < 1.0) {
      filter_.set_model_gain(K_ce_);
      offered = true;
    }
  }
  if (!offered) filter_.clear_model_gain();
  if (model_solve_) model_solve_(false);
}

}  // namespace scl::experiment
