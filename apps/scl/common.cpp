#include "common.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <sys/resource.h>
#include <sys/statvfs.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cmath>
#include <csignal>
#include <ctime>
#include <filesystem>
#include <variant>

#include "common/error.hpp"
#include "config/loader.hpp"
#include "embedded_configs.hpp"
#include "experiment/memory_estimate.hpp"

namespace scl::app {

config::LoadOptions record_options(const std::string& option, experiment::RecordSpec unset) {
  config::LoadOptions out;
  out.unset_record = unset;
  if (!option.empty()) out.record = config::parse_record_option(option);
  return out;
}

experiment::RunSpec load_spec(const std::string& config, const std::vector<std::string>& sets,
                              std::optional<std::uint64_t> seed, const config::LoadOptions& record) {
  experiment::RunSpec spec;
  const std::string name = config.empty() ? default_config_name() : config;
  bool loaded = false;
  if (config.empty() || !std::filesystem::exists(config)) {
    for (const auto& e : embedded_configs())
      if (name == e.name) {
        spec = config::load_string(e.text, std::string("<built-in>/configs/") + e.name + ".yaml", sets,
                                   record);
        loaded = true;
      }
  }
  if (!loaded) spec = config::load_file(config, sets, record);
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
  constexpr auto kStreamed = experiment::Storage::kStreamed;  // scl run and sweep stream
  const std::uint64_t need = experiment::estimate_run_memory(spec, kStreamed);
  if (need <= limit) return;
  // Name the stage that costs most, and whether its records or its working set do.
  std::size_t worst = 0;
  experiment::StageMemory worst_memory;
  for (std::size_t i = 0; i < spec.stages.size(); ++i) {
    const experiment::StageMemory m = experiment::estimate_stage_memory(spec.stages[i], kStreamed);
    if (std::max(m.record, m.working) > std::max(worst_memory.record, worst_memory.working)) {
      worst = i;
      worst_memory = m;
    }
  }
  throw InputError(fmt::format(
      "{}: the run needs an estimated {} ({} bytes), more than the memory limit of {} "
      "(--max-memory, default 2G, capped by ulimit -v/-d); largest: stages[{}] with {} of records "
      "(one streamed block of the series, and at the summary level the update history) and a {} "
      "learner/identifier working set; lower agent.sample_factor, use the epoch estimator or a "
      "sliding identification window, or raise --max-memory",
      spec.source.empty() ? spec.name : spec.source, experiment::format_bytes(need), need,
      experiment::format_bytes(limit), worst, experiment::format_bytes(worst_memory.record),
      experiment::format_bytes(worst_memory.working)));
}

void check_disk(const experiment::RunSpec& spec, const std::string& out, std::uint64_t runs,
                std::uint64_t extra) {
  namespace fs = std::filesystem;
  fs::path dir = fs::path(out).parent_path();
  if (dir.empty()) dir = ".";
  struct statvfs st {};
  if (::statvfs(dir.c_str(), &st) != 0) return;  // ensure_writable reports an unusable directory
  const std::uint64_t free = static_cast<std::uint64_t>(st.f_bavail) * st.f_frsize;
  const std::uint64_t per_run = experiment::estimate_run_disk(spec);
  const std::uint64_t need =
      runs > 0 && per_run > (UINT64_MAX - extra) / runs ? UINT64_MAX : per_run * runs + extra;
  if (need <= free) return;
  std::string levels;
  for (const auto& s : spec.stages) {
    const std::string l = s.record.level == experiment::RecordLevel::kDecimated
                              ? fmt::format("decimated:{}", s.record.every)
                              : std::string(experiment::to_string(s.record.level));
    if (levels.find(l) == std::string::npos) levels += (levels.empty() ? "" : ", ") + l;
  }
  throw InputError(fmt::format(
      "{}: {} needs an estimated {} of disk ({} bytes; {} per run at record level {}), more than the "
      "{} free on {}; record less (--record summary or decimated:N), shorten the stages or free space",
      out, runs == 1 ? "the run" : fmt::format("the {} runs", runs), experiment::format_bytes(need), need,
      experiment::format_bytes(per_run), levels, experiment::format_bytes(free), dir.string()));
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

io::StreamOptions stream_options(const std::string& option) {
  io::StreamOptions o;
  if (option.empty() || option == "integers") return o;
  if (option == "all") {
    o.compress_floats = true;
    return o;
  }
  if (option == "none") {
    o.compress_integers = false;
    return o;
  }
  throw InputError("--compress: expected integers, all or none, got \"" + option + "\"");
}

std::string default_output_path(const experiment::RunSpec& spec) {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  return fmt::format("results/{}/{}-seed{}.h5", spec.name, stamp, spec.seed);
}

namespace {

/// Epoch length of the stage's learner (QLearner::epoch_length without building one).
std::int64_t epoch_length(const experiment::StageSpec& spec, std::size_t d) {
  const auto features = static_cast<double>(d * (d + 1) / 2);
  const bool constant =
      spec.learner.constant_feature || spec.learner.estimator == agent::Estimator::kAllData;
  return static_cast<std::int64_t>(std::ceil(spec.learner.sample_factor * (features + (constant ? 1 : 0))));
}

/// "a, b, or c".
std::string any_of(const std::vector<std::string>& items) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i)
    out += (i == 0 ? "" : i + 1 == items.size() ? (items.size() > 2 ? ", or " : " or ") : ", ") + items[i];
  return out;
}

/// What to change when most of a stage's kernel updates were rejected, by the most frequent
/// reason (agent::UpdateStatus; see q_learner.cpp for where each is decided).
std::string rejection_advice(const experiment::StageMetrics& m, const experiment::StageSpec* spec) {
  const bool epoch = spec != nullptr && spec->learner.estimator == agent::Estimator::kEpoch;
  const auto* sherpa = spec != nullptr ? std::get_if<experiment::SherpaSpec>(&spec->safety) : nullptr;
  const bool keep_excitation = sherpa != nullptr && !sherpa->keep_excitation && m.interventions > 0;
  const auto with = [&](std::vector<std::string> items) {
    if (keep_excitation)
      items.insert(items.begin() + 1,
                   "keep the excitation through the filter's interventions (safety.keep_excitation: true)");
    if (epoch) items.push_back("use agent.estimator: all_data (every update solves on all the stage's data)");
    return any_of(items);
  };
  bool unexcited = spec != nullptr && std::holds_alternative<signal::NoExcitation>(spec->excitation);
  if (const auto* g = spec != nullptr ? std::get_if<signal::GaussianExcitation>(&spec->excitation) : nullptr)
    unexcited = std::all_of(g->std.begin(), g->std.end(), [](double v) { return v == 0.0; });
  if (const auto* ms = spec != nullptr ? std::get_if<signal::MultisineExcitation>(&spec->excitation) : nullptr)
    unexcited = std::all_of(ms->amplitude.begin(), ms->amplitude.end(), [](double v) { return v == 0.0; });
  const std::pair<std::int64_t, std::string> reasons[] = {
      {m.rejected_rank_deficient,
       unexcited ? std::string("rank-deficient regressors: the stage has no excitation, so its data "
                               "cannot tell the input directions apart; give one (excitation.std or "
                               "amplitude on the agent's inputs)")
                 : "rank-deficient regressors mean too little excitation: " +
                       with({"raise the excitation (excitation.std or amplitude on the agent's "
                             "inputs; check that bounds do not clip it)",
                             "raise agent.sample_factor"})},
      {m.rejected_ill_conditioned,
       fmt::format("ill-conditioned regressors (condition above agent.max_condition = {:g}): ",
                   spec != nullptr ? spec->learner.max_condition : 1e10) +
           with({"raise the excitation relative to the state",
                 "raise agent.sample_factor (an epoch spans more of the motion)",
                 "raise agent.max_condition"})},
      {m.rejected_non_finite,
       "non-finite data or solutions (the state or the kernel overflowed): " +
           any_of({"start from a stabilising policy (agent.initial_policy)",
                   "lower divergence_limit so that a diverging stage ends sooner"})},
      {m.rejected_singular_huu,
       "singular H_uu estimates (the effect of an agent input was not identified): " +
           with({"raise the excitation on the agent's inputs"})},
      {m.rejected_indefinite_huu,
       "H_uu estimates not positive definite (an LQ kernel has H_uu >= R: the noise in the data "
       "outweighs the signal): " +
           any_of({"update from more data (raise agent.update_every or agent.sample_factor)",
                   "raise the excitation", "use agent.instrument: lagged"})},
      {m.rejected_no_riccati,
       "identified models without a stabilising LQT solution (the model-based learner): " +
           any_of({"raise the excitation", "update from more data (raise agent.update_every)"})},
  };
  const auto* worst = &reasons[0];
  for (const auto& r : reasons)
    if (r.first > worst->first) worst = &r;
  return worst->second;
}

}  // namespace

std::string stage_summary(int index, const experiment::StageRecord& rec,
                          const experiment::StageSpec* spec) {
  const auto& m = rec.metrics;
  const double sim = static_cast<double>(rec.steps) * rec.dt;
  const std::int64_t attempted = m.updates_accepted + m.updates_rejected;
  std::string rejected;
  const std::pair<std::int64_t, const char*> reasons[] = {
      {m.rejected_rank_deficient, "rank-deficient"},
      {m.rejected_ill_conditioned, "ill-conditioned"},
      {m.rejected_non_finite, "non-finite"},
      {m.rejected_singular_huu, "singular H_uu"},
      {m.rejected_indefinite_huu, "H_uu not positive definite"},
      {m.rejected_no_riccati, "no Riccati solution of the identified model"}};
  for (const auto& [count, what] : reasons)
    if (count > 0) rejected += fmt::format("{}{} {}", rejected.empty() ? "" : ", ", count, what);
  if (!rejected.empty()) rejected = " (rejected: " + rejected + ")";
  const std::int64_t active = m.filter_approve + m.filter_suggest + m.filter_backup + m.filter_last_resort;
  const std::string filter =
      active == 0 ? ""
                  : fmt::format(" filter: {:.1f}% of {} active steps certified (approve {}, suggest {}, "
                                "backup {}, last resort {})",
                                100.0 * static_cast<double>(m.filter_approve + m.filter_suggest) /
                                    static_cast<double>(active),
                                active, m.filter_approve, m.filter_suggest, m.filter_backup,
                                m.filter_last_resort);
  std::string advice;
  if (2 * m.updates_rejected > attempted && m.updates_rejected > 0) {
    advice = fmt::format(" advice: {} of {} kernel updates were rejected; {}.", m.updates_rejected,
                         attempted, rejection_advice(m, spec));
  } else if (attempted == 0 && spec != nullptr && spec->learner.learning && !m.diverged) {
    const std::int64_t first = epoch_length(*spec, rec.kernel_names.size());
    advice = fmt::format(
        " advice: no kernel update was attempted: the first comes after {} steps, the stage had {}; "
        "lower agent.sample_factor or lengthen the stage.", first, rec.steps);
  }
  return fmt::format(
      "stage {} {}: {}{} rho={:.4f} gain_error={:.3g} cost_subopt={:.3g} fss_entries={} rmse={:.4g} "
      "updates={}/{}{}{} sim={:.1f}s wall={:.3f}s{}{}{}",
      index, rec.name, m.stabilising ? "stabilising" : "NOT stabilising",
      m.diverged ? fmt::format(", DIVERGED at t={:.2f}s", sim) : "", m.closed_loop_radius,
      m.gain_error, m.cost_suboptimality, m.fss_entries, m.tracking_rmse, m.updates_accepted, attempted, rejected, filter,
      sim, m.wall_seconds, advice, m.note.empty() ? "" : " note: ", m.note);
}

io::SummaryRow summary_row(std::uint64_t seed, int stage, const experiment::StageRecord& rec,
                           const std::string& config) {
  const auto& m = rec.metrics;
  io::SummaryRow r;
  r.seed = seed;
  r.stage = stage;
  r.stabilising = m.stabilising;
  r.gain_error = m.gain_error;
  r.cost_suboptimality = m.cost_suboptimality;
  r.fss_entries = m.fss_entries;
  r.tracking_rmse = m.tracking_rmse;
  r.wall_seconds = m.wall_seconds;
  r.interventions = m.interventions;
  r.fss_unfiltered = m.fss_entries_unfiltered;
  r.fss_certified = m.fss_entries_certified;
  r.diverged = m.diverged;
  r.sim_time = static_cast<double>(rec.steps) * rec.dt;
  r.updates_accepted = m.updates_accepted;
  r.rejected_rank_deficient = m.rejected_rank_deficient;
  r.rejected_ill_conditioned = m.rejected_ill_conditioned;
  r.rejected_non_finite = m.rejected_non_finite;
  r.rejected_singular_huu = m.rejected_singular_huu;
  r.rejected_indefinite_huu = m.rejected_indefinite_huu;
  r.filter_approve = m.filter_approve;
  r.filter_suggest = m.filter_suggest;
  r.filter_backup = m.filter_backup;
  r.filter_last_resort = m.filter_last_resort;
  r.config = config;
  return r;
}

io::SummaryRow summary_row(std::uint64_t seed, int stage, const io::StageSummary& st,
                           const std::string& config) {
  io::SummaryRow r;
  r.seed = seed;
  r.stage = stage;
  r.stabilising = st.stabilising;
  r.gain_error = st.gain_error;
  r.cost_suboptimality = st.cost_suboptimality;
  r.fss_entries = st.fss_entries;
  r.tracking_rmse = st.tracking_rmse;
  r.wall_seconds = st.wall_seconds;
  r.interventions = st.interventions;
  r.fss_unfiltered = st.fss_entries_unfiltered;
  r.fss_certified = st.fss_entries_certified;
  r.diverged = st.diverged;
  r.sim_time = st.sim_time;
  r.updates_accepted = st.updates_accepted;
  r.rejected_rank_deficient = st.rejected_rank_deficient;
  r.rejected_ill_conditioned = st.rejected_ill_conditioned;
  r.rejected_non_finite = st.rejected_non_finite;
  r.rejected_singular_huu = st.rejected_singular_huu;
  r.rejected_indefinite_huu = st.rejected_indefinite_huu;
  r.filter_approve = st.filter_approve;
  r.filter_suggest = st.filter_suggest;
  r.filter_backup = st.filter_backup;
  r.filter_last_resort = st.filter_last_resort;
  r.config = config;
  return r;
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
