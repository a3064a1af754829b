#pragma once
// Shared by the subcommands: loading a config (file or built-in), output naming, summaries.
#include <fmt/format.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "config/loader.hpp"
#include "experiment/record.hpp"
#include "experiment/spec.hpp"
#include "io/hdf5_writer.hpp"
#include "io/summary_table.hpp"

namespace scl::app {

enum ExitCode { kOk = 0, kRunFailure = 1, kBadInput = 2, kInterrupted = 130 };

/// Loads `config` (a file, or the name of a built-in config such as "msd/one_mass", or "" for
/// the default experiment), applies --set overrides, the record levels of `record` and the --seed
/// override.
/// @throws InputError.
experiment::RunSpec load_spec(const std::string& config, const std::vector<std::string>& sets,
                              std::optional<std::uint64_t> seed,
                              const config::LoadOptions& record = {});

/// LoadOptions for a command whose stages default to `unset` and whose --record option is
/// `option` ("" when not given). @throws InputError for a malformed option.
config::LoadOptions record_options(const std::string& option, experiment::RecordSpec unset);

/// The memory limit of a run or sweep in bytes: `option` ("2G", "512M", "1.5GiB", bytes) if not
/// empty, else kDefaultMemoryLimit; never above RLIMIT_AS or RLIMIT_DATA when those are set.
/// @throws InputError "--max-memory: expected ..." for a malformed option.
inline constexpr std::uint64_t kDefaultMemoryLimit = std::uint64_t{2} << 30;
std::uint64_t memory_limit(const std::string& option);

/// Address space a worker thread reserves besides its data (an 8 MiB stack, a 64 MiB glibc malloc
/// arena); counted against the limit only when RLIMIT_AS caps it (address_space_limited()).
inline constexpr std::uint64_t kThreadAddressSpace = std::uint64_t{72} << 20;
bool address_space_limited();

/// Refuses (InputError: the estimate and the limit) a run whose memory estimate exceeds `limit`:
/// experiment::estimate_run_memory of a streamed run (io::ResultStream), as run and sweep write.
void check_memory(const experiment::RunSpec& spec, std::uint64_t limit);

/// Refuses (InputError "<out>: ... needs an estimated X of disk ..., more than the Y free on
/// <dir>") `runs` result files of `spec` (experiment::estimate_run_disk each) and `extra` bytes
/// that would not fit the free space of the file system of `out`'s directory, before any work.
void check_disk(const experiment::RunSpec& spec, const std::string& out, std::uint64_t runs,
                std::uint64_t extra = 0);

/// Refuses (InputError "<out>: ...") an output file that would replace something other than a
/// result: an existing directory, a symbolic link, a device node, FIFO or socket, or the config
/// file `config_file` itself. A missing path or an existing regular file is fine.
void check_output_file(const std::string& out, const std::string& config_file);

/// The streamed series' compression from --compress: "integers" (default: shuffle + deflate on
/// the integer series only), "all" (the floating-point series too) or "none".
/// @throws InputError for another value.
io::StreamOptions stream_options(const std::string& option);
inline constexpr const char* kCompressHelp =
    "compression of the streamed series (shuffle + deflate 1): integers (default: the nearly "
    "constant episode, safety and status series, 8-15 % smaller files at no measurable cost), all "
    "(the floating-point series too: 1.2-1.4x smaller again on noisy runs, 3x on noise-free ones, "
    "for 6-100 % more CPU; docs/campaigns.md) or none";

/// results/<config name>/<UTC time>-seed<N>.h5
std::string default_output_path(const experiment::RunSpec& spec);

/// One line per stage on stderr: the outcome, the kernel updates with the rejected ones by reason,
/// the safety filter's modes; when most updates were rejected (or none was attempted), what to
/// change. `spec` (may be null) is the stage's config, for the advice.
std::string stage_summary(int index, const experiment::StageRecord& rec,
                          const experiment::StageSpec* spec = nullptr);

/// The summary.csv row of stage `stage` of a run, from its record or from its result file.
io::SummaryRow summary_row(std::uint64_t seed, int stage, const experiment::StageRecord& rec,
                           const std::string& config);
io::SummaryRow summary_row(std::uint64_t seed, int stage, const io::StageSummary& st,
                           const std::string& config);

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

/// Set by SIGINT/SIGTERM/SIGHUP; the runner polls it.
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
