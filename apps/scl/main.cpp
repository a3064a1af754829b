// scl: safe curriculum learning experiment runner. Exit codes: 0 ok, 1 run failure, 2 bad input,
// 130 interrupted (a valid result file marked incomplete is left).
#include <fmt/format.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <csignal>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "scl/version.hpp"

int main(int argc, char** argv) {
  // A file size limit (ulimit -f) makes write(2) fail with EFBIG, reported like a full disk,
  // instead of killing the process with SIGXFSZ.
  std::signal(SIGXFSZ, SIG_IGN);
#if defined(__GLIBC__)
  // A stage's buffers (its series, blocks of up to 16 384 rows, the learner's statistics) are
  // larger than glibc's mmap threshold, so by default each is mmap'd fresh and unmapped when freed:
  // every stage, and every run of a sweep, faults its pages in again and zeroes them. Served from
  // the heap and kept there when freed, they are reused. The peak stays the largest working set
  // (freed memory is reused, not added). Measured in-process (scl bench): msd/curriculum 1.7x,
  // msd/flat_online 1.25x faster; docs/commands.md, "Memory").
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
#endif
  CLI::App app{"scl: safe curriculum learning of tracking controllers for unknown linear systems.\n"
               "Without a subcommand, runs the default experiment."};
  app.set_version_flag("--version", std::string("scl ") + scl::kVersion);
  app.footer(
      "Examples:\n"
      "  scl                                   the default experiment (msd/safe_curriculum)\n"
      "  scl run msd/one_mass --out r.h5       a built-in config; `scl run --help` lists them\n"
      "  scl validate my_plant.yaml            check your own config, print it resolved\n"
      "  scl sweep msd/curriculum --runs 20 --out sweep && scl stats sweep\n"
      "`scl COMMAND --help` shows a command's options and an example. Documentation: README.md\n"
      "and docs/ of the source (installed: /usr/share/doc/scl).");
  app.require_subcommand(0, 1);
  app.fallthrough();  // global flags such as --quiet may follow the subcommand
  scl::app::Globals globals;
  app.add_flag("-q,--quiet", globals.quiet, "no per-stage summary or progress on stderr");
  scl::app::add_run_command(app, globals);
  scl::app::add_validate_command(app, globals);
  scl::app::add_optimum_command(app, globals);
  scl::app::add_sweep_command(app, globals);
  scl::app::add_bench_command(app, globals);
  scl::app::add_merge_command(app, globals);
  scl::app::add_stats_command(app, globals);
  scl::app::add_unpack_command(app, globals);
  auto stderr_sink = spdlog::stderr_logger_mt("scl");
  stderr_sink->set_pattern("scl: %l: %v");
  spdlog::set_default_logger(stderr_sink);
  try {
    app.parse(argc, argv);
    if (app.get_subcommands().empty()) return scl::app::run_default(globals);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : scl::app::kBadInput;
  } catch (const scl::InputError& e) {
    scl::app::eprint("scl: error: {}\n", e.what());
    return scl::app::kBadInput;
  } catch (const std::exception& e) {
    scl::app::eprint("scl: run failed: {}\n", e.what());
    return scl::app::kRunFailure;
  }
  return globals.exit_code;
}
