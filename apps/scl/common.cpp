#include "common.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <sys/resource.h>

#include <chrono>
#include <cstdint>
#include <cmath>
#include <csignal>
#include <ctime>
#include <filesystem>

#include "common/error.hpp"
#include "config/loader.hpp"
#include "embedded_configs.hpp"
#include "experiment/memory_estimate.hpp"

namespace scl::app {

experiment::RunSpec load_spec(const std::string& config, const std::vector<std::string>& sets,
                              std::optional<std::uint64_t> seed) {
  experiment::RunSpec spec;
  const std::string name = config.empty() ? default_config_name() : config;
  bool loaded = false;
  if (config.empty() || !std::filesystem::exists(config)) {
    for (const auto& e : embedded_configs())
      if (name == e.name) {
        spec = config::load_string(e.text, std::string("<built-in>/configs/") + e.name + ".yaml", sets);
        loaded = true;
      }
  }
  if (!loaded) spec = config::load_file(config, sets);
  if (seed) {
    // The resolved config stores the seed as a YAML integer, which the loader reads up to 2^63-1.
    if (*seed > static_cast<std::uint64_t>(INT64_MAX))
      throw InputError(fmt::format("--seed: expected an integer in [0, 9223372036854775807], got {}", *seed));
    spec.seed = *seed;
    spec.resolved_yaml = config::to_yaml(spec);
  }
  return spec;
}

std::uint64_t memory_limit(const std::string& option) {
  std::uint64_t limit = kDefaultMemoryLimit;
  if (!option.empty()) {
    const auto bad = [&]() {
      return InputError("--max-memory: expected a size such as 2G, 512M or 1.5GiB (binary units), got \"" +
                        option + "\"");
    };
    std::size_t used = 0;
    double value = 0.0;
    try {
      value = std::stod(option, &used);
    } catch (const std::exception&) {
      throw bad();
    }
    std::string unit = option.substr(used);
    if (unit.size() >= 3 && unit.compare(unit.size() - 2, 2, "iB") == 0) unit.erase(unit.size() - 2);
    else if (unit.size() >= 2 && unit.back() == 'B') unit.pop_back();
    double scale = 1.0;
    if (unit == "K" || unit == "k") scale = 1024.0;
    else if (unit == "M") scale = 1024.0 * 1024;
    else if (unit == "G") scale = 1024.0 * 1024 * 1024;
    else if (unit == "T") scale = 1024.0 * 1024 * 1024 * 1024;
    else if (!unit.empty()) throw bad();
    const double bytes = value * scale;
    if (!(bytes >= 1.0 && bytes < 1.8e19)) throw bad();
    limit = static_cast<std::uint64_t>(bytes);
  }
  for (const int resource : {RLIMIT_AS, RLIMIT_DATA}) {
    rlimit rl{};
    if (getrlimit(resource, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
      limit = std::min<std::uint64_t>(limit, rl.rlim_cur);
  }
  return limit;
}

bool address_space_limited() {
  rlimit rl{};
  return getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY;
}

void check_memory(const experiment::RunSpec& spec, std::uint64_t limit) {
  const std::uint64_t need = experiment::estimate_run_memory(spec);
  if (need <= limit) return;
  // Name the stage that costs most, and whether its records or its working set do.
  std::size_t worst = 0;
  experiment::StageMemory worst_memory;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    const experiment::StageMemory m = experiment::estimate_stage_memory(spec.stages[i]);
    if (std::max(m.record, m.working) > std::max(worst_memory.record, worst_memory.working)) {
      worst = i;
      worst_memory = m;
    }
  }
  throw InputError(fmt::format(
      "{}: the run needs an estimated {} ({} bytes), more than the memory limit of {} "
      "(--max-memory, default 2G, capped by ulimit -v/-d); largest: stages[{}] with {} of records "
      "(kept to the end, 5x at the write) and a {} learner/identifier working set; shorten the "
      "stages, raise dt, lower agent.sample_factor or raise --max-memory",
      spec.source.empty() ? spec.name : spec.source, experiment::format_bytes(need), need,
      experiment::format_bytes(limit), worst, experiment::format_bytes(worst_memory.record),
      experiment::format_bytes(worst_memory.working)));
}

void check_output_file(const std::string& out, const std::string& config_file) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status st = fs::symlink_status(out, ec);
  if (ec || !fs::exists(st)) return;  // nothing there (or a missing directory: created later)
  const auto refuse = [&](const std::string& what) {
    throw InputError(out + ": output path is " + what + "; refusing to replace it (choose another --out)");
  };
  if (fs::is_symlink(st)) refuse("a symbolic link");
  if (fs::is_directory(st)) refuse("an existing directory");
  if (!fs::is_regular_file(st)) refuse("not a regular file (a device, FIFO or socket)");
  if (!config_file.empty() && fs::equivalent(out, config_file, ec) && !ec) refuse("the config file");
}

std::string default_output_path(const experiment::RunSpec& spec) {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  return fmt::format("results/{}/{}-seed{}.h5", spec.name, stamp, spec.seed);
}

std::string stage_summary(int index, const experiment::StageRecord& rec) {
  const auto& m = rec.metrics;
  const double sim = static_cast<double>(rec.steps) * rec.dt;
  return fmt::format(
      "stage {} {}: {}{} rho={:.4f} gain_error={:.3g} fss_entries={} rmse={:.4g} updates={}/{} "
      "sim={:.1f}s wall={:.3f}s{}{}",
      index, rec.name, m.stabilising ? "stabilising" : "NOT stabilising",
      m.diverged ? fmt::format(", DIVERGED at t={:.2f}s", sim) : "", m.closed_loop_radius,
      m.gain_error, m.fss_entries, m.tracking_rmse, m.updates_accepted,
      m.updates_accepted + m.updates_rejected, sim, m.wall_seconds, m.note.empty() ? "" : " note: ",
      m.note);
}

std::atomic<bool>& stop_flag() {
  static std::atomic<bool> flag{false};
  return flag;
}

namespace {
extern "C" void on_signal(int) { stop_flag().store(true); }
double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

void install_signal_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGHUP, on_signal);  // a dropped ssh session: keep what was computed
}

Progress::Progress(bool enabled) : enabled_(enabled && isatty(STDERR_FILENO)), start_(now_seconds()) {}

void Progress::update(int stage, std::int64_t done, std::int64_t total, double dt) {
  if (!enabled_) return;
  const double frac = total > 0 ? static_cast<double>(done) / static_cast<double>(total) : 1.0;
  const int width = 30;
  const int filled = static_cast<int>(frac * width);
  const double elapsed = now_seconds() - start_;
  const double rate = elapsed > 0 ? static_cast<double>(done) * dt / elapsed : 0.0;
  eprint("\r  stage {} [{}{}] {:5.1f}% t={:.1f}s {:.0f} sim-s/s", stage,
             std::string(static_cast<std::size_t>(filled), '#'),
             std::string(static_cast<std::size_t>(width - filled), ' '), 100.0 * frac,
             static_cast<double>(done) * dt, rate);
  drawn_ = true;
}

void Progress::finish() {
  if (enabled_ && drawn_) eprint("\r\033[K");
  drawn_ = false;
  start_ = now_seconds();
}

}  // namespace scl::app
