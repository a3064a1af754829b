#pragma once
// The safety filter sits between the agent and the plant (SPEC §1 step 3, §6): it may replace the
// proposed input with a certified one.
#include <Eigen/Dense>
#include <cstdint>

#include "interval/propagation.hpp"

namespace scl::safety {

class SafeSet;

enum class Mode : std::int8_t { kInactive = -1, kApprove = 0, kSuggest = 1, kBackup = 2, kLastResort = 3 };

enum class BackupSource : std::int8_t {
  kNone = 0,
  kAgentGain = 1,
  kStored = 2,
  kPerturbed = 3,
  kRandom = 4,
  kModelGain = 5,
  kHeldPolicy = 6,  ///< StepInput::K_fallback (transfer.hold's held policy), LastResort::kHeldPolicy
};

struct Decision {
  Mode mode{Mode::kInactive};
  int backup_steps_left{0};  ///< steps the backup in use will still be followed
  int candidates_tried{0};   ///< backup projections computed this step
  int backup_index{-1};      ///< slot of the backup in use in the bounded store, -1 none
  /// Where the gain that certified this step (approve, suggest) or that is applied (backup,
  /// last resort) came from.
  BackupSource backup_source{BackupSource::kNone};
  bool intervened() const { return mode == Mode::kSuggest || mode == Mode::kBackup || mode == Mode::kLastResort; }
};

/// What the filter sees at step k.
struct StepInput {
  Eigen::Ref<const Eigen::VectorXd> X_meas;   ///< measured augmented state [x; r]
  Eigen::Ref<const Eigen::MatrixXd> K_policy; ///< m x (n+p) full gain: agent rows + supervisor rows
  Eigen::Ref<const Eigen::VectorXd> excitation;  ///< e_k on every input row
  /// m x (n+p), or nullptr (then K_policy): the trusted policy the last resort kHeldPolicy
  /// applies (transfer.hold's held policy, the previous stage's policy on the held inputs).
  const Eigen::MatrixXd* K_fallback{nullptr};
};

/// Time spent inside a filter (scl bench --profile), accumulated while set_profile() holds it.
struct FilterProfile {
  double search_seconds{0.0};       ///< certifying actions (approve, suggest), projections included
  double propagation_seconds{0.0};  ///< interval one-step successors and backup projections
  std::int64_t searches{0};         ///< actions certified (the agent's and suggested ones)
  std::int64_t projections{0};      ///< backup projections
  void add(const FilterProfile& o) {
    search_seconds += o.search_seconds;
    propagation_seconds += o.propagation_seconds;
    searches += o.searches;
    projections += o.projections;
  }
};

class SafetyFilter {
 public:
  virtual ~SafetyFilter() = default;
  /// Records the measured state (grows the safe set, indexes visited states).
  virtual void observe(const Eigen::Ref<const Eigen::VectorXd>& X_meas) = 0;
  /// `u` holds the saturated proposal on entry and the input to apply on exit. Does not allocate.
  virtual Decision filter(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u) = 0;
  /// The identified interval model of the augmented dynamics; before the first call the filter
  /// is inactive.
  virtual void set_model(const interval::IntervalModel& model) = 0;
  /// A model-based backup candidate, m x (n+p) in plant input order (the certainty-equivalent
  /// gain of the identified model, SHERPA's model_backup), until clear_model_gain(). A filter
  /// without such a candidate ignores it.
  virtual void set_model_gain(const Eigen::Ref<const Eigen::MatrixXd>& /*K*/) {}
  virtual void clear_model_gain() {}
  /// Whether the filter would approve `u` (saturated) as the action of the policy in.K_policy
  /// from in.X_meas, checking only that policy as the backup; changes no decision state and
  /// draws no random number (transfer.hold asks it before handing an input over).
  /// Does not allocate. A filter without a model, or without certificates, returns false.
  virtual bool would_approve(const StepInput& /*in*/, const Eigen::Ref<const Eigen::VectorXd>& /*u*/) {
    return false;
  }
  /// The safe set over the restricted states, for the record; nullptr if the filter keeps none.
  virtual const SafeSet* sss() const { return nullptr; }
  /// Accumulates the filter's internal timing into `profile` (nullptr: off, the default). A
  /// filter without internal parts ignores it.
  virtual void set_profile(FilterProfile* /*profile*/) {}
};

/// The trivial filter: approves everything, never active (ablations and tests).
class PassThrough final : public SafetyFilter {
 public:
  void observe(const Eigen::Ref<const Eigen::VectorXd>&) override {}
  Decision filter(const StepInput&, Eigen::Ref<Eigen::VectorXd>) override { return {}; }
  void set_model(const interval::IntervalModel&) override {}
};

}  // namespace scl::safety
