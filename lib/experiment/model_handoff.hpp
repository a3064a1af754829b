#pragma once
// Online identification handed on to the safety filter (SPEC §5–6): the least-squares estimate
// of [A B] and F becomes, at each new solve, the filter's interval model of the augmented
// dynamics [x; r] and, with `safety.model_backup`, every `model_backup_every` steps the
// certainty-equivalent LQT gain of its midpoint (same Q, R, γ and supervisor rows as the
// agent's task). It knows the filter only through safety::SafetyFilter.
#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "experiment/model_prior.hpp"
#include "experiment/spec.hpp"
#include "experiment/stage_profile.hpp"
#include "interval/interval_model.hpp"
#include "safety/safety_filter.hpp"
#include "sysid/identifier.hpp"
#include "sysid/least_squares_identifier.hpp"

namespace scl::experiment {

class ModelHandoff {
 public:
  /// What one observed transition did.
  struct Step {
    bool valid{false};      ///< a model exists (identified, or the prior)
    bool new_model{false};  ///< a new solve, handed to the filter at this step
  };

  /// Identifies when the stage has a safety filter, `sysid.enabled` or the model-based learner;
  /// else enabled() is false
  /// and observe() must not be called. `model_solve` (may be empty) brackets the model gain
  /// (RunOptions::model_solve): its DARE, which allocates at its first solve and after a failed
  /// one (agent::LqtOptimum), not otherwise.
  ModelHandoff(const StageSpec& spec, const agent::LqtTask& task,
               const Eigen::MatrixXd& supervisor_K, safety::SafetyFilter& filter,
               std::function<void(bool)> model_solve = {});
  ModelHandoff(const ModelHandoff&) = delete;
  ModelHandoff& operator=(const ModelHandoff&) = delete;

  bool enabled() const { return identifier_ != nullptr; }
  /// A prior interval model (sysid.carry; model_prior.hpp), sizes as the identifier's: handed
  /// to the filter at once (it is active from the next step), and every later solve is
  /// intersected with it. Call before the first observe(), only if enabled(). Allocates.
  void set_prior(const sysid::UncertainModel& prior);
  /// Feeds the measured transition (y, u) → y_next of step `k` and the agent's excitation sample
  /// of that step (size m; `sysid.estimator: instrumental` uses it as an instrument, being
  /// independent of the measurement noise). Does not allocate, except the model gain's DARE (see
  /// the constructor).
  Step observe(const Eigen::Ref<const Eigen::VectorXd>& y,
               const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& y_next,
               const Eigen::Ref<const Eigen::VectorXd>& excitation, std::int64_t k);
  /// As above with no excitation known (a zero sample: the instrumental estimator then has the
  /// delayed instruments only).
  Step observe(const Eigen::Ref<const Eigen::VectorXd>& y,
               const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& y_next, std::int64_t k) {
    return observe(y, u, y_next, no_excitation_, k);
  }
  /// The current model: the estimate (valid once a first solve succeeded), or with a prior the
  /// prior until then and the intersection of both afterwards.
  const sysid::UncertainModel& model() const {
    return have_prior_ ? combined_ : identifier_->model();
  }
  /// The identifier's own estimate from this stage's data (no prior), valid once it has solved:
  /// what the model-based learner (agent.algorithm: model_based) solves the Riccati equation of.
  const sysid::UncertainModel& estimate() const { return identifier_->model(); }
  /// Solves with an A or B entry disjoint from the prior.
  std::int64_t prior_conflicts() const { return prior_conflicts_; }
  /// The interval model last handed to the filter.
  const interval::IntervalModel& interval_model() const { return imodel_; }
  /// Accumulates the handoff's share of observe() (set_model, the model gain) into
  /// `profile->handoff_seconds` (nullptr: off).
  void set_profile(StageProfile* profile) { profile_ = profile; }
  /// Names of [vec(A) vec(B) vec(F)], row-major ("A[0,1]"); empty when not enabled.
  const std::vector<std::string>& parameter_names() const { return names_; }

 private:
  void hand_on(const sysid::UncertainModel& est);
  void offer_model_gain();

  std::unique_ptr<sysid::Identifier> identifier_;
  Eigen::VectorXd no_excitation_;
  safety::SafetyFilter& filter_;
  Eigen::Index n_, p_;
  interval::IntervalModel imodel_;
  std::vector<std::string> names_;
  std::int64_t seen_updates_{0};
  bool have_prior_{false};
  sysid::UncertainModel prior_, combined_;
  PriorEnds prior_ends_;  ///< prior_'s ends, for the intersection at every new model
  std::int64_t prior_conflicts_{0};
  // The model-based backup (SherpaSpec::model_backup).
  bool model_backup_{false};
  int model_backup_every_{0};
  std::int64_t last_gain_step_{-1};
  agent::LqtTask task_est_;  ///< the agent's task with the identified midpoint's T, B1
  Eigen::MatrixXd supervisor_K_;
  // The model gain's workspace, sized for the stage's task: the gain is solved for a new model
  // every model_backup_every steps, and allocating its temporaries was most of its cost.
  agent::LqtOptimum optimum_;
  agent::ClosedLoopRadius radius_;
  Eigen::MatrixXd K_ce_;  ///< m x (n+p), the full gain
  std::function<void(bool)> model_solve_;
  StageProfile* profile_{nullptr};
};

}  // namespace scl::experiment
