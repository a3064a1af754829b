#pragma once
// Shared by the subcommands: loading a config (file or built-in), output naming, summaries.
#include <fmt/format.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "experiment/record.hpp"
#include "experiment/spec.hpp"

namespace scl::app {

enum ExitCode { kOk = 0, kRunFailure = 1, kBadInput = 2, kInterrupted = 130 };

/// Loads `config` (a file, or the name of a built-in config such as "msd/one_mass", or "" for
/// the default experiment), applies --set overrides and the --seed override.
/// @throws InputError.
experiment::RunSpec load_spec(const std::string& config, const std::vector<std::string>& sets,
                              std::optional<std::uint64_t> seed);

/// results/<config name>/<UTC time>-seed<N>.h5
std::string default_output_path(const experiment::RunSpec& spec);

/// One line per stage on stderr.
std::string stage_summary(int index, const experiment::StageRecord& rec);

/// Diagnostics on stderr that never throw. fmt::print throws when the write fails (stderr on a
/// full disk, say), which would end a sweep's worker thread in std::terminate or replace the
/// error being reported; a lost diagnostic is the lesser evil.
template <class... Args>
void eprint(fmt::format_string<Args...> format, Args&&... args) noexcept {
  try {
    const std::string text = fmt::format(format, std::forward<Args>(args)...);
    (void)!std::fwrite(text.data(), 1, text.size(), stderr);
  } catch (...) {
  }
}

/// Set by SIGINT/SIGTERM; the runner polls it.
std::atomic<bool>& stop_flag();
void install_signal_handlers();

/// Progress bar on stderr when it is a terminal; otherwise does nothing.
class Progress {
 public:
  explicit Progress(bool enabled);
  void update(int stage, std::int64_t done, std::int64_t total, double dt);
  void finish();

 private:
  bool enabled_;
  double start_;
  bool drawn_{false};
};

}  // namespace scl::app
