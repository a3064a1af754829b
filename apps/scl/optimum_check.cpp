#include "optimum_check.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <variant>

#include "agent/lqt_task.hpp"
#include "experiment/learning_agent.hpp"
#include "experiment/stage_runner.hpp"

namespace scl::app {

StageOptimum stage_optimum(const experiment::StageSpec& st) {
  const auto model = experiment::build_plant(st.plant, st.dt);
  const signal::Reference ref(st.reference, st.dt);
  StageOptimum s{agent::make_lqt_task(model, ref, st.task), {}, {}, std::nan(""), {}};
  s.supervisor_K = experiment::supervisor_gain(st.supervisor, s.task, &s.note);
  s.optimum = agent::lqt_optimum(s.task, s.supervisor_K);
  if (s.optimum.ok())
    s.radius = agent::closed_loop_radius(s.task, agent::full_gain(s.task, s.optimum.K, s.supervisor_K));
  return s;
}

std::vector<std::string> unstabilising_optimum_warnings(const experiment::RunSpec& spec) {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    const auto& st = spec.stages[i];
    const StageOptimum so = stage_optimum(st);
    if (!so.optimum.ok()) continue;
    const double rho = so.radius;
    if (rho < 1.0) continue;
    const double gamma = so.task.gamma;
    out.push_back(fmt::format(
        "warning: stage {} ({}): the discounted optimum K* does not stabilise the true plant: "
        "rho(A - B K*) = {:.6g} >= 1. The discount gamma = {} is per step: at dt = {} s its "
        "horizon dt/(1 - gamma) is {:.3g} s, over which the unstable mode costs little; learning "
        "converges to this K*, under which the state does not decay. Raise agent.discount "
        "towards 1 or lower task.input_weight (docs/method.md, \"Discount and stability\").",
        i, st.name, rho, gamma, st.dt, st.dt / (1.0 - gamma)));
  }
  return out;
}

std::vector<std::string> unsafe_start_warnings(const experiment::RunSpec& spec) {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    const auto& st = spec.stages[i];
    const bool stated = !std::holds_alternative<experiment::NoInitialPolicy>(st.initial_policy);
    const bool transferred = i > 0 && st.transfer.enabled;
    if (!stated && transferred) continue;
    const StageOptimum so = stage_optimum(st);
    const auto& task = so.task;
    Eigen::MatrixXd K0 = Eigen::MatrixXd::Zero(task.m_a(), task.n + task.p);  // H0 = I or 0
    if (stated) {
      const Eigen::MatrixXd H0 = *experiment::initial_policy_kernel(st, task, so.supervisor_K);
      const Eigen::Index nx = task.n + task.p, ma = task.m_a();
      K0 = H0.bottomRightCorner(ma, ma).ldlt().solve(H0.bottomLeftCorner(ma, nx));
    }
    const double rho = agent::closed_loop_radius(task, agent::full_gain(task, K0, so.supervisor_K));
    const double sqrt_gamma = std::sqrt(task.gamma);
    const bool pi = st.learner.algorithm == agent::Algorithm::kPolicyIteration && st.learner.learning;
    if (stated && rho >= 1.0) {
      out.push_back(fmt::format(
          "warning: stage {} ({}): the stated agent.initial_policy does not stabilise the true plant: "
          "rho(A - B K0) = {:.6g} >= 1{}",
          i, st.name, rho,
          pi && sqrt_gamma * rho >= 1.0
              ? fmt::format(", and sqrt(gamma) rho = {:.6g} >= 1: policy iteration cannot evaluate it", sqrt_gamma * rho)
              : ""));
    } else if (!stated && pi && sqrt_gamma * rho >= 1.0) {
      out.push_back(fmt::format(
          "warning: stage {} ({}): policy iteration starts from K0 = 0 (H0 = {}), under which "
          "sqrt(gamma) rho(A - B K0) = {:.6g} >= 1: the discounted cost of the first policy is "
          "infinite and its evaluation meaningless; give a stabilising start, agent.initial_policy "
          "(a gain or a prior model; docs/own-plant.md)",
          i, st.name, st.initial_kernel == experiment::NewEntries::kIdentity ? "I" : "0", sqrt_gamma * rho));
    }
  }
  return out;
}

std::vector<std::string> noisy_model_free_warnings(const experiment::RunSpec& spec) {
  std::vector<std::string> out;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    const auto& st = spec.stages[i];
    const auto& l = st.learner;
    if (!l.learning || l.algorithm == agent::Algorithm::kModelBased) continue;
    if (l.estimator == agent::Estimator::kAllData && l.instrument != agent::Instrument::kNone)
      continue;
    double sigma = 0.0;
    for (double s : st.noise.std) sigma = std::max(sigma, std::abs(s));
    if (!(sigma > 0.0)) continue;
    out.push_back(fmt::format(
        "warning: stage {} ({}): measurement noise (noise.std up to {:.3g}) with the model-free "
        "{} estimator, which the noise biases: on 30 generated unstable plants at noise.std = "
        "1e-3 it ends with a gain error of 0.5 or more on 8 (median 0.066), and no model-free "
        "setting of scl does better than 4; agent.algorithm: model_based learns from the same "
        "data to a median of 1.8e-3, none above 0.05 (docs/own-plant.md, \"Noisy "
        "measurements\")",
        i, st.name, sigma, l.estimator == agent::Estimator::kEpoch ? "epoch" : "least-squares"));
  }
  return out;
}

}  // namespace scl::app
