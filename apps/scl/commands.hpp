#pragma once
#include <CLI/CLI.hpp>

namespace scl::app {

struct Globals {
  bool quiet{false};
  int exit_code{0};
};

// Each registers its subcommand; the callback stores the exit code in globals.exit_code.
void add_run_command(CLI::App& app, Globals& globals);
void add_validate_command(CLI::App& app, Globals& globals);
void add_optimum_command(CLI::App& app, Globals& globals);
void add_sweep_command(CLI::App& app, Globals& globals);
void add_bench_command(CLI::App& app, Globals& globals);
void add_merge_command(CLI::App& app, Globals& globals);
void add_stats_command(CLI::App& app, Globals& globals);
void add_unpack_command(CLI::App& app, Globals& globals);

/// `scl` with no subcommand: the default experiment, default output path.
int run_default(const Globals& globals);

}  // namespace scl::app
