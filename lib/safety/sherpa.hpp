#pragma once
// SHERPA safety filter (Mannucci et al., IEEE TNNLS 29(4) 2018; thesis §5.3.3, §8.4.1; SPEC §6).
// Each step, with an identified interval model: the proposed action is approved if its one-step
// interval successor lies in the SSS and a backup policy exists from it — a linear gain whose
// interval projection stays in the SSS, becomes narrow (radius <= δ on the closeness states) and
// ends inside the δ-box of a visited safe state between h_min and h_max steps. Otherwise up to
// `action_tries` random actions are tried (suggest); otherwise the stored backup is followed for
// its projected length (backup); otherwise the last resort applies.
//
// Options for the original's flaws, each recorded in the result's config:
//  - keep_excitation: backups and suggestions carry the excitation sample, certified with the
//    excitation interval, so interventions keep persistence of excitation (thesis §V.A);
//  - noise_in_initial: the initial interval is the measurement ± noise bound, not a point;
//  - include_supervisor: projections use the supervisor's gain rows (and its excitation
//    interval) instead of ignoring the supervisor's inputs.
#include <Eigen/Dense>
#include <vector>

#include "common/rng.hpp"
#include "interval/propagation.hpp"
#include "safety/safe_set.hpp"
#include "safety/safety_filter.hpp"

namespace scl::safety {

enum class LastResort {
  kBackupGain,   ///< the last certified backup gain, else the agent's gain (default)
  kZeroInput,    ///< agent inputs to zero
  kPassThrough,  ///< apply the agent's proposal (the original's behaviour; must be chosen)
  kModelGain,    ///< the model-based gain (set_model_gain), else as kBackupGain
  /// StepInput::K_fallback, the trusted policy (transfer.hold's held policy, which the stage
  /// then flies again until the filter would approve the agent); K_policy when the stage gives
  /// none (K_fallback nullptr).
  kHeldPolicy,
};

/// Set representation of the backup projections (the one-step successor is a box either way).
enum class SetRepresentation {
  kInterval,  ///< boxes, interval::Propagator::project (the original's)
  kZonotope,  ///< zonotopes of order zonotope_order, interval::Propagator::project_zonotope
};

struct SherpaParams {
  // Geometry, in indices of X = [x; r].
  std::vector<int> restricted;
  Eigen::VectorXd fss_lower, fss_upper, reach;
  std::vector<int> closeness;
  Eigen::VectorXd delta;
  int h_min{16};
  int h_max{21};
  int backup_tries{10};   ///< candidate gains projected per certification
  int action_tries{10};   ///< random actions tried in suggest mode
  int max_backups{10};    ///< bounded backup store
  double perturbation{0.15};        ///< elementwise factor in [1 − p, 1 + p] (thesis)
  double random_probability{0.1};   ///< α: a candidate is random (factor in [1 − 3p, 1 + 3p])
  bool keep_excitation{false};
  Eigen::VectorXd excitation_radius;  ///< m: bound on |e − mean| per input (e.g. 3σ)
  Eigen::VectorXd excitation_mean;    ///< m
  bool noise_in_initial{true};
  Eigen::VectorXd noise_radius;       ///< n + p: bound on the measurement error (0 on r)
  bool include_supervisor{true};
  /// scl extension: try the gain given to set_model_gain (e.g. the certainty-equivalent LQT gain
  /// of the identified model) as the second candidate, after the agent's gain.
  bool model_backup{false};
  LastResort last_resort{LastResort::kBackupGain};
  /// scl option: the last resort (uncertified anyway) adds the agent's excitation sample to the
  /// agent rows, so the data the agent learns from stays excited through long interventions.
  /// Without keep_excitation the original drops it; with keep_excitation the gains carry it.
  bool excite_last_resort{false};
  /// scl option: in a run of consecutive last-resort steps, search (approve, then suggest) on
  /// every `search_every`-th step only; the steps between apply the last resort at once
  /// (candidates_tried 0). 1: search every step, as the original.
  int search_every{1};
  SetRepresentation sets{SetRepresentation::kInterval};
  int zonotope_order{2};              ///< generators kept: order · (n + p), with kZonotope
  /// Closeness searches the δ-cells around the query too (exact over the stored states), not
  /// only the query's own cell (VisitedIndex).
  bool closeness_neighbours{false};
  Eigen::VectorXd u_lower, u_upper;   ///< saturation, m
  std::vector<int> agent_rows;        ///< input rows the filter may change
};

class Sherpa final : public SafetyFilter {
 public:
  Sherpa(const SherpaParams& params, std::uint64_t seed);
  void observe(const Eigen::Ref<const Eigen::VectorXd>& X_meas) override;
  Decision filter(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u) override;
  void set_model(const interval::IntervalModel& model) override;
  /// The model-based candidate (m x (n+p), full plant gain; only the agent rows are used).
  /// Copies into preallocated storage.
  void set_model_gain(const Eigen::Ref<const Eigen::MatrixXd>& K) override;
  void clear_model_gain() override { have_model_gain_ = false; }
  bool would_approve(const StepInput& in, const Eigen::Ref<const Eigen::VectorXd>& u) override;
  const SafeSet* sss() const override { return &sss_; }
  void set_profile(FilterProfile* profile) override { profile_ = profile; }
  bool has_model_gain() const { return have_model_gain_; }
  const SafeSet& safe_set() const { return sss_; }
  const VisitedIndex& visited() const { return visited_; }

 private:
  /// Searches a backup gain from the interval state (mid, rad); on success stores it as the
  /// plan with its certified length and returns true.
  bool certify_from(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad,
                    const Eigen::Ref<const Eigen::MatrixXd>& K_policy, int* tried);
  /// Projects the gain; returns the certified length (0: not certified).
  int project(const Eigen::Ref<const Eigen::MatrixXd>& K, const Eigen::Ref<const Eigen::VectorXd>& mid,
              const Eigen::Ref<const Eigen::VectorXd>& rad);
  /// Action-certification: successor of (X0 ± r0) under the point input u must be in the SSS
  /// and admit a backup.
  bool certify_action(const Eigen::Ref<const Eigen::VectorXd>& u, const Eigen::Ref<const Eigen::MatrixXd>& K_policy, int* tried);
  void apply_gain(const Eigen::Ref<const Eigen::MatrixXd>& K, const StepInput& in, Eigen::Ref<Eigen::VectorXd> u) const;
  /// Makes the last found backup the plan and reports it in d.
  void adopt_found(Decision* d);
  void last_resort_fallback(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u, Decision* d) const;
  /// The last-resort mode (SherpaParams::last_resort) into u and d.
  void last_resort(const StepInput& in, Eigen::Ref<Eigen::VectorXd> u, Decision* d) const;
  /// Stores K in the bounded ring; returns its slot.
  int remember(const Eigen::Ref<const Eigen::MatrixXd>& K);

  SherpaParams p_;
  Rng rng_;
  SafeSet sss_;
  VisitedIndex visited_;
  interval::Propagator prop_;
  bool have_model_{false};
  Eigen::Index nx_, m_;
  // Workspace, sized once.
  Eigen::VectorXd x0_mid_, x0_rad_, x1_mid_, x1_rad_, zero_u_, e_mid_, e_rad_, u_try_;
  Eigen::MatrixXd candidate_, K_proj_;
  std::vector<Eigen::MatrixXd> store_;   ///< bounded backup store (ring)
  int store_next_{0}, store_size_{0};
  Eigen::MatrixXd plan_K_, found_K_;     ///< backup being followed, last found
  int plan_steps_{0}, found_steps_{0};
  int streak_{0};                        ///< consecutive last-resort steps so far
  int plan_index_{-1}, found_slot_{-1};
  BackupSource plan_source_{BackupSource::kNone}, found_source_{BackupSource::kNone};
  bool have_plan_gain_{false};
  Eigen::MatrixXd model_K_;              ///< model-based candidate
  bool have_model_gain_{false};
  FilterProfile* profile_{nullptr};
};

}  // namespace scl::safety
