#include <fmt/format.h>

#include <cstdio>

#include "commands.hpp"
#include "common.hpp"
#include "optimum_check.hpp"

namespace scl::app {

void add_validate_command(CLI::App& app, Globals& globals) {
  auto config = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  CLI::App* cmd = app.add_subcommand("validate", "check a config and print it resolved (every default filled in)");
  cmd->add_option("config", *config, "config file or built-in name")->required();
  cmd->add_option("--set", *sets, "override a config value: yaml.path=value (repeatable)");
  cmd->callback([config, sets, &globals]() {
    const auto spec = load_spec(*config, *sets, std::nullopt);
    fmt::print("{}", spec.resolved_yaml);
    std::fflush(stdout);  // the resolved config first, then the warnings
    for (const auto& w : unstabilising_optimum_warnings(spec)) eprint("scl validate: {}\n", w);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
