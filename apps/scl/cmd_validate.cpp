#include <fmt/format.h>

#include "commands.hpp"
#include "common.hpp"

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
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
