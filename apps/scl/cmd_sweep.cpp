// Local Monte Carlo sweep: runs seeds first_seed .. first_seed+runs-1 on a pool of threads, one
// HDF5 per run and a summary.csv with one row per run and stage. Each run is independent and
// seeded only by its own seed, so results do not depend on --jobs.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "config/loader.hpp"
#include "experiment/run.hpp"
#include "io/hdf5_writer.hpp"
#include "scl/version.hpp"

namespace scl::app {

namespace {

struct SweepArgs {
  std::string config;
  int runs{0};
  std::uint64_t first_seed{1};
  int jobs{0};
  std::string out;
  std::vector<std::string> sets;
  std::string shard;  ///< "i/n": this process runs share i (0-based) of n
  bool resume{false};
};

/// Parses "i/n" with 0 <= i < n. @throws InputError.
std::pair<int, int> parse_shard(const std::string& s) {
  int i = -1, n = 0;
  char slash = 0;
  std::istringstream in(s);
  if (!(in >> i >> slash >> n) || slash != '/' || !in.eof() || n < 1 || i < 0 || i >= n)
    throw InputError("--shard: expected i/n with 0 <= i < n, got \"" + s + "\"");
  return {i, n};
}

struct RunRow {
  std::uint64_t seed{0};
  bool ok{false};
  std::string error;
  std::vector<experiment::StageMetrics> stages;
};

int sweep_command(const SweepArgs& args, const Globals& globals) {
  spdlog::set_level(globals.quiet ? spdlog::level::err : spdlog::level::warn);
  if (args.runs < 1) throw InputError("--runs: expected a positive number of runs");
  const experiment::RunSpec base = load_spec(args.config, args.sets, std::nullopt);
  const std::filesystem::path dir(args.out);
  io::ensure_writable((dir / "summary.csv").string());
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const int jobs = std::max(1, std::min(args.jobs > 0 ? args.jobs : static_cast<int>(hw), std::max(1, args.runs)));

  install_signal_handlers();
  // This shard's seeds: a contiguous block of the runs.
  int first = 0, last = args.runs;
  if (!args.shard.empty()) {
    const auto [i, n] = parse_shard(args.shard);
    first = static_cast<int>(static_cast<long long>(args.runs) * i / n);
    last = static_cast<int>(static_cast<long long>(args.runs) * (i + 1) / n);
  }
  const int count = last - first;
  std::vector<RunRow> rows(static_cast<std::size_t>(count));
  std::atomic<int> next{0};
  std::atomic<int> done_count{0}, resumed{0};
  std::mutex print_mutex;
  auto worker = [&]() {
    for (int i = next++; i < count; i = next++) {
      if (stop_flag().load()) return;
      RunRow& row = rows[static_cast<std::size_t>(i)];
      row.seed = args.first_seed + static_cast<std::uint64_t>(first + i);
      const auto file = dir / fmt::format("{}-seed{}.h5", base.name, row.seed);
      if (args.resume && std::filesystem::exists(file)) {
        try {
          const io::RunSummary done = io::read_summary(file.string());
          if (done.complete && done.seed == row.seed) {
            for (const auto& st : done.stages) {
              experiment::StageMetrics m;
              m.stabilising = st.stabilising;
              m.gain_error = st.gain_error;
              m.fss_entries = st.fss_entries;
              m.tracking_rmse = st.tracking_rmse;
              m.wall_seconds = st.wall_seconds;
              m.interventions = st.interventions;
              row.stages.push_back(m);
            }
            row.ok = true;
            ++resumed;
            ++done_count;
            continue;
          }
        } catch (const std::exception&) {
          // Not a complete result: run it again (the write replaces it atomically).
        }
      }
      try {
        experiment::RunSpec spec = base;
        spec.seed = row.seed;
        spec.resolved_yaml = config::to_yaml(spec);
        experiment::RunOptions opts;
        opts.stop = &stop_flag();
        const auto record = experiment::run(spec, kVersion, opts);
        if (!record.complete) return;  // interrupted: no file for this run
        io::write_hdf5(record, file.string());
        for (const auto& st : record.stages) row.stages.push_back(st.metrics);
        row.ok = true;
      } catch (const std::exception& e) {
        row.error = e.what();
        std::lock_guard<std::mutex> lock(print_mutex);
        fmt::print(stderr, "scl sweep: run seed {} failed: {}\n", row.seed, e.what());
      }
      const int d = ++done_count;
      if (!globals.quiet && isatty(2)) {
        std::lock_guard<std::mutex> lock(print_mutex);
        fmt::print(stderr, "\r  {}/{} runs", d, count);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int j = 0; j < jobs; ++j) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (!globals.quiet && isatty(2)) fmt::print(stderr, "\n");

  // summary.csv: complete or absent, like every result file.
  const auto summary = dir / "summary.csv";
  int failures = 0;
  std::vector<io::SummaryRow> table;
  for (const auto& row : rows) {
    if (!row.ok) {
      ++failures;
      continue;
    }
    for (std::size_t s = 0; s < row.stages.size(); ++s) {
      const auto& m = row.stages[s];
      table.push_back({row.seed, static_cast<int>(s), m.stabilising, m.gain_error, m.fss_entries,
                       m.tracking_rmse, m.wall_seconds, m.interventions, base.name});
    }
  }
  io::write_summary_csv(table, summary.string());
  // Stabilising rate after the last stage, for the log.
  int stab = 0, complete = 0;
  for (const auto& row : rows)
    if (row.ok && !row.stages.empty()) {
      ++complete;
      stab += row.stages.back().stabilising ? 1 : 0;
    }
  if (!globals.quiet)
    fmt::print(stderr, "scl sweep: {} runs ({} resumed, {} failed), stabilising after the last stage: {}/{}; wrote {}\n",
               count, resumed.load(), failures, stab, complete, summary.string());
  if (stop_flag().load()) return kInterrupted;
  return failures > 0 ? kRunFailure : kOk;
}

}  // namespace

void add_sweep_command(CLI::App& app, Globals& globals) {
  auto args = std::make_shared<SweepArgs>();
  CLI::App* cmd = app.add_subcommand("sweep", "Monte Carlo sweep over seeds, in parallel on this machine");
  cmd->add_option("config", args->config, "config file or built-in name")->required();
  cmd->add_option("--runs", args->runs, "number of runs (seeds first-seed ...)")->required();
  cmd->add_option("--first-seed", args->first_seed, "first seed (default 1)");
  cmd->add_option("--jobs", args->jobs, "parallel runs (default: number of cores)");
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--set", args->sets, "override a config value: yaml.path=value (repeatable)");
  cmd->add_option("--shard", args->shard, "run only share i of n (0-based), e.g. 2/4: a contiguous block of the seeds");
  cmd->add_flag("--resume", args->resume, "skip runs whose result file is complete (their metrics are read back)");
  cmd->callback([args, &globals]() { globals.exit_code = sweep_command(*args, globals); });
}

}  // namespace scl::app
