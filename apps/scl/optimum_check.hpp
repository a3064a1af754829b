#pragma once
// Whether each stage's discounted optimum K* stabilises the true plant (`scl optimum`,
// `scl validate` warn when it does not).
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "experiment/spec.hpp"

namespace scl::app {

/// A stage's LQT task on its true model, the supervisor's gain and the DARE optimum with the
/// closed-loop spectral radius of the true plant under it (NaN when the DARE fails).
struct StageOptimum {
  agent::LqtTask task;
  Eigen::MatrixXd supervisor_K;
  agent::Optimum optimum;
  double radius{0.0};
  std::string note;  ///< from the supervisor's design
};
StageOptimum stage_optimum(const experiment::StageSpec& stage);

/// One message per stage whose discounted optimum K* (DARE of the true model with the stage's
/// γ, the supervisor's rows closed in) leaves the true plant unstable: ρ(A − B K*) ≥ 1. γ is per
/// step, so a small γ at a small dt is a short horizon (γ = 0.8 at dt = 0.01 s: dt/(1 − γ) =
/// 0.05 s) over which an unstable mode costs little. Stages whose DARE fails give no message
/// (`scl optimum` reports them). Empty when every optimum stabilises.
std::vector<std::string> unstabilising_optimum_warnings(const experiment::RunSpec& spec);

/// One message per stage whose start is known before the run (a stated agent.initial_policy, or
/// H0 = I or 0 where nothing is transferred) and unsafe: a stated policy that leaves the true
/// plant unstable, ρ(A − B K0) ≥ 1, or policy iteration from a gain with √γ·ρ(A − B K0) ≥ 1,
/// whose discounted cost (the first policy evaluation) is infinite. Stages that start from the
/// previous stage's kernel are not judged (their start is learned).
std::vector<std::string> unsafe_start_warnings(const experiment::RunSpec& spec);

/// One message per learning stage with measurement noise (a noise.std > 0) whose learner is
/// model-free least squares (`estimator: epoch`, or `all_data` with `instrument: none`): the
/// noise in the regressors biases it, and on generated unstable plants it often ends far from K*
/// (tests/experiment/generated_learning_test.cpp, "[.survey]"); the message points to
/// `agent.algorithm: model_based`. The instrumental variants and model_based are not warned about.
std::vector<std::string> noisy_model_free_warnings(const experiment::RunSpec& spec);

}  // namespace scl::app
