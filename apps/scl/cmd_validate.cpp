#include <fmt/format.h>

#include <cstdio>

#include "commands.hpp"
#include "common.hpp"
#include "experiment/memory_estimate.hpp"
#include "optimum_check.hpp"

namespace scl::app {

void add_validate_command(CLI::App& app, Globals& globals) {
  auto config = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  auto max_memory = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("validate", "check a config and print it resolved (every default filled in)");
  cmd->footer("Example: scl validate msd/one_mass --set stages[0].duration=20");
  cmd->add_option("config", *config, "config file or built-in name")->required();
  cmd->add_option("--set", *sets, "override a config value: yaml.path=value (repeatable)");
  cmd->add_option("--max-memory", *max_memory, "the memory limit to compare the estimate with (default 2G)");
  cmd->callback([config, sets, max_memory, &globals]() {
    const auto spec = load_spec(*config, *sets, std::nullopt);
    const std::uint64_t limit = memory_limit(*max_memory);
    const std::uint64_t need = experiment::estimate_run_memory(spec, experiment::Storage::kStreamed);
    // A YAML comment, so the output still loads as the resolved config.
    fmt::print("{}# memory estimate: {} bytes ({}) per run; limit {}{}\n", spec.resolved_yaml, need,
               experiment::format_bytes(need), experiment::format_bytes(limit),
               need > limit ? ": over the limit, scl run and sweep refuse it" : "");
    const std::uint64_t disk = experiment::estimate_run_disk(spec);
    fmt::print("# disk estimate: {} bytes ({}) per result file at its record levels\n", disk,
               experiment::format_bytes(disk));
    std::fflush(stdout);  // the resolved config first, then the warnings
    for (const auto& w : unstabilising_optimum_warnings(spec)) eprint("scl validate: {}\n", w);
    for (const auto& w : unsafe_start_warnings(spec)) eprint("scl validate: {}\n", w);
    for (const auto& w : noisy_model_free_warnings(spec)) eprint("scl validate: {}\n", w);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
