#pragma once
// The learner's side of a stage (SPEC §1 steps 2 and 5, §4): the LQT task of the true plant
// and reference, the Q-learner with its exploration noise, and the supervisor's fixed rows.
// Each step: act(y) proposes u, cost(y, u) prices the input finally applied, observe(...)
// feeds the transition to the learner.
#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "agent/q_learner.hpp"
#include "experiment/environment.hpp"
#include "experiment/spec.hpp"
#include "signal/excitation.hpp"
#include "sysid/uncertain_model.hpp"

namespace scl::experiment {

/// What a stage hands on to the next (SPEC §7).
struct Carry {
  Eigen::MatrixXd H;                      ///< final kernel of the previous stage
  std::vector<std::string> kernel_names;  ///< its signal names
  Eigen::MatrixXd supervisor_K;           ///< the previous stage's supervisor gain
  std::vector<std::string> supervisor_input_names;
  std::vector<std::string> X_names;  ///< columns of supervisor_K
  const PlantSpec* plant{nullptr};   ///< the previous stage's plant
  /// The previous stage's final interval model (model.valid false: none) and the names of its
  /// states and inputs (rows/columns of A and B).
  sysid::UncertainModel model;
  std::vector<std::string> state_names, input_names;
};

/// A stage's initial kernel when it is carried over from the previous stage (SPEC §7).
struct KernelTransfer {
  Eigen::MatrixXd H;
  /// Per kernel signal: index in the previous kernel, -1 new, -2 seeded from the supervisor.
  std::vector<int> source_index;
  std::string note;
};

/// The initial kernel of a stage from the previous one (SPEC §7).
KernelTransfer transferred_kernel(const TransferSpec& spec, const Carry& previous,
                                  const std::vector<std::string>& kernel_names,
                                  const std::vector<std::string>& agent_input_names);

/// The initial kernel of the stage's stated initial policy (agent.initial_policy; README "Your own
/// plant"), or nullopt when it states none. `supervisor_K` is the stage's supervisor gain (a prior
/// model's optimum closes it in). @throws std::invalid_argument for a spec the loader rejects.
std::optional<Eigen::MatrixXd> initial_policy_kernel(const StageSpec& spec,
                                                     const agent::LqtTask& task,
                                                     const Eigen::MatrixXd& supervisor_K);

/// Supervisor gain (m_s x (n+p)) of a stage; problems are appended to `note`.
Eigen::MatrixXd supervisor_gain(const SupervisorSpec& spec, const agent::LqtTask& task,
                                std::string* note);

/// Relative gain error ‖K − K*‖_F / ‖K*‖_F (∞ when K* is unavailable).
double gain_error(const Eigen::MatrixXd& K, const Eigen::MatrixXd& K_star);

class LearningAgent {
 public:
  /// `previous` (nullptr in the first stage) is the kernel to transfer from. The excitation
  /// draws from the stream (seed, stage, kExcitation).
  LearningAgent(const StageSpec& spec, const Environment& env, const Carry* previous,
                std::uint64_t seed, int stage_index);
  LearningAgent(const LearningAgent&) = delete;
  LearningAgent& operator=(const LearningAgent&) = delete;

  /// u = −K y + e on the agent's rows, −k_s y + e on the supervisor's, before saturation.
  /// Does not allocate.
  void act(const Eigen::Ref<const Eigen::VectorXd>& y, Eigen::Ref<Eigen::VectorXd> u);
  /// c = y'Q1y + u_a'Ru_a for the agent's rows u_a of the applied input `u`; keeps u_a for
  /// observe(). Does not allocate.
  double cost(const Eigen::Ref<const Eigen::VectorXd>& y,
              const Eigen::Ref<const Eigen::VectorXd>& u);
  /// agent.algorithm: model_based — the identified model each update solves the LQT Riccati
  /// equation of (the stage's identifier, the filter's when SHERPA is on; it must outlive the
  /// agent). `solve` (may be empty) brackets that solve, the one allocating part
  /// (RunOptions::model_solve). Call before the first observe().
  void set_model_source(const sysid::UncertainModel* model, std::function<void(bool)> solve = {}) {
    model_source_ = model;
    model_solve_ = std::move(solve);
  }
  bool model_based() const { return model_based_; }
  /// The relative cost suboptimality (J(K) − J*)/J* of agent gain K (m_a x (n+p)) on the true
  /// plant with the supervisor's rows: J(K) = tr(P_K Σ0), P_K the discounted cost matrix of the
  /// closed loop (P = Q1 + KᵀRK + γ A_Kᵀ P A_K), J* = tr(P* Σ0) with P* the optimum's Riccati
  /// solution, Σ0 = initial_moment(). ∞ if the discounted cost is unbounded, √γ ρ(A_K) ≥ 1 (K*
  /// itself need only satisfy √γ ρ < 1); NaN without an optimum. Allocates.
  double suboptimality(const Eigen::MatrixXd& K) const;
  /// Σ0 = E[X0 X0ᵀ] of the stage's initial augmented state X0 = [x0; r0] (x0 uniform per state
  /// in its initial_state range, r0 from the sinusoids' amplitudes and phase ranges); the
  /// identity when X0 is always 0.
  const Eigen::MatrixXd& initial_moment() const { return Sigma0_; }

  /// The learner's transition (y, u_a, c, y_next); an accepted update also updates full_gain().
  /// Does not allocate.
  agent::UpdateOutcome observe(const Eigen::Ref<const Eigen::VectorXd>& y, double cost,
                               const Eigen::Ref<const Eigen::VectorXd>& y_next);

  /// e of the last act(), on every plant input.
  const Eigen::VectorXd& excitation() const { return e_; }
  /// m x (n+p) gain of the policy: the agent's rows from the current kernel, the supervisor's.
  const Eigen::MatrixXd& full_gain() const { return K_full_; }
  /// transfer.hold: whether some agent inputs are still driven by the held policy's
  /// rows. act() then applies those rows and keeps the agent's own proposal in free_proposal().
  bool holding() const { return holding_; }
  /// The gain act() applies: full_gain() with the held rows replaced by the supervisor's.
  const Eigen::MatrixXd& applied_gain() const { return holding_ ? K_applied_ : K_full_; }
  /// While holding: the last act()'s proposal with the agent's own rows on the held inputs.
  const Eigen::VectorXd& free_proposal() const { return u_free_; }
  /// Hands the held inputs to the agent until its next accepted kernel update, which puts them
  /// back with the supervisor until the filter would approve the new gain.
  void release() { holding_ = false; }
  /// Puts the held inputs back with the held policy (the filter's last resort fell back on it,
  /// safety.last_resort: held_policy) until the filter would approve the agent again. No-op
  /// without held inputs.
  void hold_again() { holding_ = !held_rows_.empty(); }
  /// The held policy's full gain: full_gain() with the held rows replaced (full_gain() when the
  /// stage holds nothing), whether or not it is being flown now.
  const Eigen::MatrixXd& held_gain() const { return held_rows_.empty() ? K_full_ : K_applied_; }
  /// Number of agent inputs held with the supervisor at the start of the stage.
  int held_inputs() const { return static_cast<int>(held_rows_.size()); }
  const agent::QLearner& learner() const { return learner_; }
  const agent::LqtTask& task() const { return task_; }
  const Eigen::MatrixXd& supervisor_K() const { return supervisor_K_; }
  const agent::Optimum& optimum() const { return optimum_; }
  const Eigen::MatrixXd& initial_H() const { return initial_H_; }
  /// Set when the kernel was carried over from the previous stage.
  const KernelTransfer* transfer() const { return transferred_ ? &transfer_ : nullptr; }
  /// Where the initial kernel came from when a stated initial policy set it ("" otherwise).
  const std::string& initial_note() const { return initial_note_; }
  /// Numerical trouble met while setting up (supervisor LQR, the optimum).
  const std::string& note() const { return note_; }
  bool learning() const { return learning_; }

 private:
  agent::LqtTask task_;
  std::string note_;
  Eigen::MatrixXd supervisor_K_;
  agent::Optimum optimum_;
  KernelTransfer transfer_;
  bool transferred_{false};
  std::string initial_note_;
  Eigen::MatrixXd initial_H_;
  agent::QLearner learner_;
  bool learning_;
  std::unique_ptr<signal::Excitation> excitation_;
  Eigen::MatrixXd K_full_;
  bool holding_{false};
  std::vector<int> held_rows_;  ///< plant input rows held with the supervisor
  Eigen::MatrixXd hold_K_;      ///< their supervisor gain rows, on this stage's X
  Eigen::MatrixXd K_applied_;
  Eigen::VectorXd u_free_;
  void update_applied_gain();
  /// The model-based update: the certainty-equivalent kernel of the identified model.
  agent::UpdateOutcome model_update();
  Eigen::VectorXd e_, Ky_, u_a_, Q1y_, Ru_a_;
  bool model_based_{false};
  const sysid::UncertainModel* model_source_{nullptr};
  std::function<void(bool)> model_solve_;
  agent::LqtTask task_est_;  ///< the task with the identified model's T and B1
  Eigen::MatrixXd Sigma0_;
};

}  // namespace scl::experiment
