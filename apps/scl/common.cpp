#include "common.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <ctime>
#include <filesystem>

#include "common/error.hpp"
#include "config/loader.hpp"
#include "embedded_configs.hpp"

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
    spec.seed = *seed;
    spec.resolved_yaml = config::to_yaml(spec);
  }
  return spec;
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
