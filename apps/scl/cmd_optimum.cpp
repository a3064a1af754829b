// Each stage's optimal gain K* for its true model and the closed-loop spectral radius, as JSON.
#include <fmt/format.h>

#include <cmath>

#include "agent/lqt_task.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "experiment/stage_runner.hpp"
#include "optimum_check.hpp"

namespace scl::app {

namespace {

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  return fmt::format("{:.17g}", v);
}

std::string json_strings(const std::vector<std::string>& v) {
  std::string out = "[";
  for (std::size_t i = 0; i < v.size(); ++i) out += (i ? ", \"" : "\"") + v[i] + "\"";
  return out + "]";
}

std::string json_matrix(const Eigen::MatrixXd& M) {
  std::string out = "[";
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    out += i ? ", [" : "[";
    for (Eigen::Index j = 0; j < M.cols(); ++j) out += (j ? ", " : "") + json_number(M(i, j));
    out += "]";
  }
  return out + "]";
}

}  // namespace

void add_optimum_command(CLI::App& app, Globals& globals) {
  auto config = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  CLI::App* cmd = app.add_subcommand("optimum", "print each stage's K* (DARE of the true model) and closed-loop spectral radius as JSON");
  cmd->footer("Example: scl optimum aircraft/himat_pitch");
  cmd->add_option("config", *config, "config file or built-in name")->required();
  cmd->add_option("--set", *sets, "override a config value: yaml.path=value (repeatable)");
  cmd->callback([config, sets, &globals]() {
    const auto spec = load_spec(*config, *sets, std::nullopt);
    std::string out = "{\n  \"config\": \"" + spec.name + "\",\n  \"stages\": [";
    for (std::size_t i = 0; i < spec.stages.size(); ++i) {
      const auto& st = spec.stages[i];
      const StageOptimum so = stage_optimum(st);
      const auto& task = so.task;
      const auto& opt = so.optimum;
      const std::string& note = so.note;
      const double rho = so.radius;
      out += fmt::format(
          "{}\n    {{\"index\": {}, \"name\": \"{}\", \"ok\": {}, \"message\": \"{}\", "
          "\"state_and_reference_names\": {}, \"agent_inputs\": {}, \"K\": {}, "
          "\"closed_loop_spectral_radius\": {}, \"dare_residual\": {}}}",
          i ? "," : "", i, st.name, opt.ok() ? "true" : "false", note + opt.dare.message,
          json_strings(task.X_names), json_strings(st.task.agent_inputs), json_matrix(opt.K),
          json_number(rho), json_number(opt.dare.residual));
    }
    out += "\n  ]\n}\n";
    fmt::print("{}", out);
    for (const auto& w : unstabilising_optimum_warnings(spec)) eprint("scl optimum: {}\n", w);
    for (const auto& w : unsafe_start_warnings(spec)) eprint("scl optimum: {}\n", w);
    for (const auto& w : noisy_model_free_warnings(spec)) eprint("scl optimum: {}\n", w);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
