#include "optimum_check.hpp"

#include <fmt/format.h>

#include <cmath>

#include "agent/lqt_task.hpp"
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
        "towards 1 or lower task.input_weight (README \"Discount and stability\").",
        i, st.name, rho, gamma, st.dt, st.dt / (1.0 - gamma)));
  }
  return out;
}

}  // namespace scl::app
