// Local Monte Carlo sweep: runs seeds first_seed .. first_seed+runs-1 on a pool of threads, one
// HDF5 per run and a summary.csv with one row per run and stage. Each run is independent and
// seeded only by its own seed, so results do not depend on --jobs.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <system_error>
#include <thread>

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "common/sha256.hpp"
#include "config/loader.hpp"
#include "experiment/memory_estimate.hpp"
#include "experiment/run.hpp"
#include "io/hdf5_writer.hpp"
#include "scl/version.hpp"
#include "shard_pack.hpp"

namespace scl::app {

namespace {

constexpr int kMaxJobs = 256;
/// --emit-slurm packs each shard (--pack) from this many runs of the campaign on, unless
/// --no-pack: a thousand result files or more is where a cluster's file count starts to matter
/// (docs/campaigns.md).
constexpr int kPackDefaultRuns = 1000;
/// --pack holds a batch of compressed runs in memory: runs estimated above this are refused.
constexpr std::uint64_t kMaxPackedRunBytes = std::uint64_t{256} << 20;

struct SweepArgs {
  std::string config;
  int runs{0};
  std::uint64_t first_seed{1};
  std::optional<int> jobs;
  std::string out;
  std::string max_memory;
  std::vector<std::string> sets;
  std::string shard;  ///< "i/n": this process runs share i (0-based) of n
  std::string record;  ///< --record: "" (the config's, else summary), full, summary, decimated:N
  std::string compress;  ///< --compress: "" (integers), integers, all, none
  bool resume{false};
  std::optional<bool> pack;  ///< --pack / --no-pack; unset: off (on for --emit-slurm of kPackDefaultRuns runs)
  std::string emit_slurm;  ///< write a submission script instead of running
  int slurm_shards{4};
  std::string slurm_time{"01:00:00"};
  int slurm_cpus{2};
  std::string slurm_mem{"4G"};
  std::string slurm_merge_time;  ///< "": from the run count (merge_time_limit)
  std::string slurm_merge_mem;   ///< "": from the run count (merge_memory)
  std::string slurm_partition;
};

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

/// The merge job's time limit for `runs` runs, as Slurm's [D-]HH:MM:SS: measured on a 2-core
/// machine (docs/campaigns.md), `scl merge` verifies a run file in 1.6 ms of CPU and joins 10⁵
/// summary rows in 3 s; a cluster file system's open and read of a small file can take ten
/// times as long, so 20 ms a run, and at least 10 minutes.
std::string merge_time_limit(long long runs) {
  const long long seconds = std::max(600LL, runs / 50);  // 20 ms a run
  const long long d = seconds / 86400, h = seconds % 86400 / 3600, m = seconds % 3600 / 60,
                  sec = seconds % 60;
  return d > 0 ? fmt::format("{}-{:02}:{:02}:{:02}", d, h, m, sec)
               : fmt::format("{:02}:{:02}:{:02}", h, m, sec);
}

/// The merge job's memory for `runs` runs: measured, 378 MB for the summaries of 10⁵ runs
/// (3.8 KB a run, the rows of every stage held until summary.csv is written); twice that and
/// 512 MiB, in Slurm's M (MiB).
std::string merge_memory(long long runs) {
  const long long mib = 512 + (runs * 8 + 1023) / 1024;  // 8 KiB a run
  return fmt::format("{}M", mib);
}

/// A bash script that submits a job array (one task per shard) and a merge job that runs after
/// all of them succeeded. Nothing Slurm-specific lives in the runner: each task is a plain
/// `scl sweep --shard`. Every path is absolute and quoted (checked under a real single-node
/// Slurm by scripts/slurm-test, with a space in the output path).
int emit_slurm(const SweepArgs& a, const std::string& self) {
  namespace fs = std::filesystem;
  if (a.slurm_shards < 1) throw InputError("--slurm-shards: expected a positive number");
  // Slurm's default MaxArraySize is 1001 (array indices 0-1000); sbatch rejects a larger array
  // unless the cluster raised it (docs/campaigns.md).
  constexpr int kSlurmDefaultMaxArraySize = 1001;
  if (a.slurm_shards > kSlurmDefaultMaxArraySize)
    eprint("scl sweep: --slurm-shards {} exceeds Slurm's default MaxArraySize of {}; sbatch refuses "
           "the array unless the cluster's MaxArraySize is larger (scontrol show config | grep "
           "MaxArraySize); use at most {} shards and more runs per shard\n",
           a.slurm_shards, kSlurmDefaultMaxArraySize, kSlurmDefaultMaxArraySize);
  const std::string out = fs::absolute(a.out).lexically_normal().string();
  // #SBATCH lines are parsed by sbatch, not bash: a double-quoted value may hold spaces, and a
  // '%' is a filename pattern there ('%%' is a literal one).
  if (out.find_first_of("\"\n\\") != std::string::npos)
    throw InputError("--out: a path with a double quote, backslash or newline cannot be used in a Slurm script");
  std::string log_dir;
  for (char c : out + "/logs") log_dir += c == '%' ? std::string("%%") : std::string(1, c);
  const std::string config = fs::exists(a.config) ? fs::absolute(a.config).string() : a.config;
  std::string sets;
  for (const auto& s : a.sets) sets += " --set " + shell_quote(s);
  if (!a.record.empty()) sets += " --record " + shell_quote(a.record);
  if (!a.compress.empty()) sets += " --compress " + shell_quote(a.compress);
  if (a.pack.value_or(a.runs >= kPackDefaultRuns)) sets += " --pack";
  const std::string part = a.slurm_partition.empty() ? "" : "#SBATCH --partition=" + a.slurm_partition + "\n";
  std::string shards;
  for (int i = 0; i < a.slurm_shards; ++i) shards += " " + shell_quote(out + "/shard-" + std::to_string(i));
  const std::string text = fmt::format(R"(#!/usr/bin/env bash
# Generated by `scl sweep --emit-slurm`: {runs} runs of {config} in {n} shards, then a merge.
# Submit with: bash {file}
set -euo pipefail
mkdir -p {qout}/logs
array=$(sbatch --parsable <<'SBATCH'
#!/usr/bin/env bash
#SBATCH --job-name=scl-sweep
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --mem={mem}
#SBATCH --time={time}
{part}#SBATCH --output="{logs}/shard-%a.log"
exec {scl} sweep {qconfig} --runs {runs} --first-seed {first} --jobs {cpus} --shard "$SLURM_ARRAY_TASK_ID/{n}" --resume --out {qout}/shard-"$SLURM_ARRAY_TASK_ID"{sets}
SBATCH
)
# The merge runs once every task succeeded; if one fails it is cancelled instead of pending.
merge=$(sbatch --parsable --dependency=afterok:${{array%%;*}} --kill-on-invalid-dep=yes <<'SBATCH'
#!/usr/bin/env bash
#SBATCH --job-name=scl-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem={merge_mem}
#SBATCH --time={merge_time}
{part}#SBATCH --output="{logs}/merge.log"
exec {scl} merge{shards} --out {qout}
SBATCH
)
printf 'submitted array job %s and merge job %s (afterok); results in %s\n' "${{array%%;*}}" "${{merge%%;*}}" {qout}/summary.csv
)",
      fmt::arg("runs", a.runs), fmt::arg("config", config), fmt::arg("n", a.slurm_shards),
      fmt::arg("file", a.emit_slurm), fmt::arg("qout", shell_quote(out)), fmt::arg("logs", log_dir),
      fmt::arg("last", a.slurm_shards - 1), fmt::arg("cpus", a.slurm_cpus), fmt::arg("mem", a.slurm_mem),
      fmt::arg("time", a.slurm_time), fmt::arg("part", part), fmt::arg("scl", shell_quote(self)),
      fmt::arg("qconfig", shell_quote(config)), fmt::arg("first", a.first_seed), fmt::arg("sets", sets),
      fmt::arg("shards", shards),
      fmt::arg("merge_mem", a.slurm_merge_mem.empty() ? merge_memory(a.runs) : a.slurm_merge_mem),
      fmt::arg("merge_time", a.slurm_merge_time.empty() ? merge_time_limit(a.runs) : a.slurm_merge_time));
  std::ofstream f(a.emit_slurm);
  f << text;
  if (!f.good()) throw InputError(a.emit_slurm + ": cannot write the Slurm script");
  fs::permissions(a.emit_slurm, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  return kOk;
}

/// Parses "i/n" with 0 <= i < n. @throws InputError.
std::pair<int, int> parse_shard(const std::string& s) {
  int i = -1, n = 0;
  char slash = 0;
  std::istringstream in(s);
  if (!(in >> i >> slash >> n) || slash != '/' || !in.eof() || n < 1 || i < 0 || i >= n)
    throw InputError("--shard: expected i/n with 0 <= i < n, got \"" + s + "\"");
  return {i, n};
}

/// True if process `pid` has exited but is not reaped yet (state Z in /proc/<pid>/stat): a
/// writer killed with its parent, under a PID 1 that does not reap (a container), stays a zombie.
bool is_zombie(pid_t pid) {
  std::ifstream in(fmt::format("/proc/{}/stat", pid));
  std::string stat;
  if (!std::getline(in, stat)) return false;
  const auto paren = stat.rfind(')');  // "pid (comm) S ...": comm may hold spaces or ')'
  return paren != std::string::npos && paren + 2 < stat.size() && stat[paren + 2] == 'Z';
}

/// Removes "<name>.h5.tmp.<pid>" files in `dir` left by a process that no longer exists (kill -9
/// during a write); a live writer's temporary is left alone. Returns how many were removed.
int remove_stale_temporaries(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  int removed = 0;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const auto at = name.rfind(".tmp.");
    if (at == std::string::npos || !it->is_regular_file(ec) || it->is_symlink(ec)) continue;
    const std::string base = name.substr(0, at), pid_text = name.substr(at + 5);
    const bool ours = (base.size() > 3 && base.compare(base.size() - 3, 3, ".h5") == 0) || base == "summary.csv";
    if (!ours || pid_text.empty() || pid_text.size() > 9 ||
        pid_text.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const auto pid = static_cast<pid_t>(std::stol(pid_text));
    if (pid <= 0 || (::kill(pid, 0) != 0 && errno == ESRCH) || is_zombie(pid)) {
      std::error_code rm;
      if (fs::remove(it->path(), rm)) ++removed;
    }
  }
  return removed;
}

struct RunRow {
  std::uint64_t seed{0};
  bool ok{false};
  std::string error;
  std::vector<io::SummaryRow> stages;  ///< one summary row per stage
};

int sweep_command(const SweepArgs& args, const Globals& globals) {
  spdlog::set_level(globals.quiet ? spdlog::level::err : spdlog::level::warn);
  if (args.runs < 1) throw InputError("--runs: expected a positive number of runs");
  if (args.jobs && (*args.jobs < 1 || *args.jobs > kMaxJobs))
    throw InputError(fmt::format("--jobs: expected a number from 1 to {}, got {}", kMaxJobs, *args.jobs));
  constexpr auto kMaxSeed = static_cast<std::uint64_t>(INT64_MAX);  // what a resolved config holds
  if (args.first_seed > kMaxSeed || static_cast<std::uint64_t>(args.runs - 1) > kMaxSeed - args.first_seed)
    throw InputError(fmt::format("--first-seed: seeds {} .. {} + {} exceed the largest seed 9223372036854775807",
                                 args.first_seed, args.first_seed, args.runs - 1));
  experiment::RecordSpec sweep_default;  // docs/config-reference.md, `record`
  sweep_default.level = experiment::RecordLevel::kSummary;
  const experiment::RunSpec base =
      load_spec(args.config, args.sets, std::nullopt, record_options(args.record, sweep_default));
  const io::StreamOptions stream_opts = stream_options(args.compress);
  if (!args.emit_slurm.empty())
    return emit_slurm(args, std::filesystem::canonical("/proc/self/exe").string());
  const std::filesystem::path dir(args.out);
  io::ensure_writable((dir / "summary.csv").string());
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  int jobs = std::max(1, std::min(args.jobs ? *args.jobs : static_cast<int>(hw), args.runs));
  // Memory: one process, `jobs` runs at a time. A run that cannot fit alone is refused; a sweep
  // whose parallel runs cannot fit runs fewer at a time.
  const std::uint64_t limit = memory_limit(args.max_memory);
  check_memory(base, limit);
  const std::uint64_t per_run = std::max<std::uint64_t>(1, experiment::estimate_run_memory_without_baseline(
                                                                  base, experiment::Storage::kStreamed)) +
                                 (address_space_limited() ? kThreadAddressSpace : 0);
  const std::uint64_t fit = (limit - std::min(limit, experiment::kBaselineBytes)) / per_run;
  if (fit < static_cast<std::uint64_t>(jobs)) {
    eprint("scl sweep: {} parallel runs of an estimated {} each exceed the memory limit of {}; running {} at a time\n",
           jobs, experiment::format_bytes(per_run), experiment::format_bytes(limit), fit);
    jobs = static_cast<int>(std::max<std::uint64_t>(1, fit));
  }

  if (args.resume) {
    const int stale = remove_stale_temporaries(dir);
    if (stale > 0 && !globals.quiet)
      eprint("scl sweep: removed {} temporary file(s) of interrupted writers in {}\n", stale, dir.string());
  }
  // --pack; a --resume of a directory holding a pack goes on packing into it.
  bool pack = args.pack.value_or(false);
  if (!args.pack && args.resume && std::filesystem::exists(ShardPack::pack_path(dir, base.name))) {
    pack = true;
    if (!globals.quiet)
      eprint("scl sweep: {} exists: resuming into it (--pack; --no-pack to leave it alone)\n",
             ShardPack::pack_path(dir, base.name).string());
  }
  std::unique_ptr<ShardPack> packer;
  if (pack) {
    const std::uint64_t run_disk = experiment::estimate_run_disk(base);
    if (run_disk > kMaxPackedRunBytes)
      throw InputError(fmt::format("--pack: a run of {} is estimated at {} (above {}); a pack is for many small runs: "
                                   "record less (--record summary or decimated:N) or sweep without --pack",
                                   base.name, experiment::format_bytes(run_disk),
                                   experiment::format_bytes(kMaxPackedRunBytes)));
    check_output_file(ShardPack::pack_path(dir, base.name).string(), base.source);
    packer = std::make_unique<ShardPack>(dir, base.name, kVersion, args.resume, globals.quiet);
  }
  install_signal_handlers();
  // This shard's seeds: a contiguous block of the runs.
  int first = 0, last = args.runs;
  if (!args.shard.empty()) {
    const auto [i, n] = parse_shard(args.shard);
    first = static_cast<int>(static_cast<long long>(args.runs) * i / n);
    last = static_cast<int>(static_cast<long long>(args.runs) * (i + 1) / n);
  }
  const int count = last - first;
  // Every path this sweep will write, checked before any work.
  check_output_file((dir / "summary.csv").string(), base.source);
  for (int i = 0; i < count; ++i) {
    const auto seed = args.first_seed + static_cast<std::uint64_t>(first + i);
    const auto file = dir / fmt::format("{}-seed{}.h5", base.name, seed);
    check_output_file(file.string(), base.source);
    if (i == 0) io::ensure_writable(file.string());  // a name with '/' has its own directory
  }
  // Disk: the files still to write (a replaced file frees its old bytes at the rename; `jobs`
  // temporaries exist at once) and summary.csv (a few hundred bytes a row), before any work.
  std::uint64_t to_write = static_cast<std::uint64_t>(jobs);
  for (int i = 0; i < count; ++i) {
    std::error_code ec;
    const auto seed = args.first_seed + static_cast<std::uint64_t>(first + i);
    if (!std::filesystem::exists(dir / fmt::format("{}-seed{}.h5", base.name, seed), ec)) ++to_write;
  }
  // With --pack, the pack is another copy of the runs (the old and new pack exist at once while a
  // batch is written; compressed, they take less than the files they come from).
  check_disk(base, (dir / fmt::format("{}-seed{}.h5", base.name, args.first_seed + first)).string(),
             std::min<std::uint64_t>(to_write, static_cast<std::uint64_t>(count)) +
                 (packer ? static_cast<std::uint64_t>(count) : 0),
             512 * static_cast<std::uint64_t>(count) * base.stages.size());
  std::vector<RunRow> rows(static_cast<std::size_t>(count));
  std::atomic<int> next{0};
  std::atomic<int> done_count{0}, resumed{0}, failed_count{0};
  const auto start = std::chrono::steady_clock::now();
  std::mutex print_mutex;
  // A pack that cannot be written (a full disk) stops the sweep: the runs stay as files, which
  // --resume packs.
  std::atomic<bool> pack_failed{false};
  std::string pack_failure;
  const auto pack_error = [&](const std::string& what) {
    std::lock_guard<std::mutex> lock(print_mutex);
    if (!pack_failed.exchange(true)) pack_failure = what;
  };
  // Hands a finished result file to the pack (with --pack); false if the pack failed.
  const auto pack_file = [&](std::uint64_t seed, const std::filesystem::path& file) {
    if (!packer) return true;
    try {
      packer->add(seed, file);
      return true;
    } catch (const std::exception& e) {
      pack_error(e.what());
      return false;
    }
  };
  auto worker = [&]() {
    for (int i = next++; i < count; i = next++) {
      if (stop_flag().load() || pack_failed.load()) return;
      RunRow& row = rows[static_cast<std::size_t>(i)];
      row.seed = args.first_seed + static_cast<std::uint64_t>(first + i);
      const auto file = dir / fmt::format("{}-seed{}.h5", base.name, row.seed);
      std::error_code exists_error;
      experiment::RunSpec spec = base;
      spec.seed = row.seed;
      spec.resolved_yaml = config::to_yaml(spec);
      // Reused only if complete, made by this very config (provenance) and undamaged; fills
      // row.stages. Returns why not.
      const auto reusable = [&](const std::filesystem::path& f) -> std::string {
        try {
          const io::RunSummary done = io::read_summary(f.string());
          std::string why;
          if (!done.complete) why = "incomplete";
          else if (done.seed != row.seed) why = fmt::format("seed {} in the file", done.seed);
          else if (done.config_sha256 != Sha256::of(spec.resolved_yaml))
            why = "made by another config or other --set values (config_sha256 differs)";
          else why = io::verify_result(f.string());
          if (!why.empty()) return why;
          for (std::size_t s = 0; s < done.stages.size(); ++s)
            row.stages.push_back(summary_row(row.seed, static_cast<int>(s), done.stages[s], base.name));
          return "";
        } catch (const std::exception& e) {
          return e.what();
        }
      };
      std::string reuse_error;
      bool reused = false;
      if (args.resume && std::filesystem::exists(file, exists_error)) {
        reuse_error = reusable(file);
        if (reuse_error.empty()) {
          reused = true;
          if (!pack_file(row.seed, file)) return;
        } else {
          reuse_error = file.string() + ": rerun: " + reuse_error;
        }
      } else if (args.resume && packer) {
        // The packed run, checked like a file (unpacked to a temporary: read_summary and
        // verify_result read files).
        const auto unpacked = dir / fmt::format("{}-seed{}.unpack.h5.tmp.{}", base.name, row.seed, ::getpid());
        try {
          if (packer->extract(row.seed, unpacked.string())) {
            reuse_error = reusable(unpacked);
            reused = reuse_error.empty();
            if (!reused) reuse_error = fmt::format("{} seed {}: rerun: {}", ShardPack::pack_path(dir, base.name).string(),
                                                   row.seed, reuse_error);
          }
        } catch (const std::exception& e) {
          reuse_error = fmt::format("{} seed {}: rerun: {}", ShardPack::pack_path(dir, base.name).string(), row.seed,
                                    e.what());
        }
        std::error_code rm;
        std::filesystem::remove(unpacked, rm);
      }
      if (reused) {
        row.ok = true;
        ++resumed;
        ++done_count;
        continue;
      }
      row.stages.clear();
      if (!reuse_error.empty()) {
        // Not reusable: run it again (the write replaces it atomically).
        std::lock_guard<std::mutex> lock(print_mutex);
        if (!globals.quiet) eprint("scl sweep: {}\n", reuse_error);
      }
      try {
        // Streamed to "<file>.tmp.<pid>" (the disk estimate reserved), renamed when complete.
        io::ResultStream stream(file.string(), experiment::estimate_run_disk(spec), stream_opts);
        experiment::RunOptions opts;
        opts.stop = &stop_flag();
        opts.sink = &stream;
        const auto record = experiment::run(spec, kVersion, opts);
        if (!record.complete) return;  // interrupted: no file for this run (the stream removes it)
        stream.commit(record);
        for (std::size_t s = 0; s < record.stages.size(); ++s)
          row.stages.push_back(
              summary_row(row.seed, static_cast<int>(s), record.stages[s], base.name));
        row.ok = true;
        if (!pack_file(row.seed, file)) return;
      } catch (const std::exception& e) {
        row.error = e.what();
        std::lock_guard<std::mutex> lock(print_mutex);
        eprint("\nscl sweep: run seed {} failed: {}\n", row.seed, e.what());
        ++failed_count;
      }
      const int d = ++done_count;
      if (!globals.quiet && isatty(2)) {
        std::lock_guard<std::mutex> lock(print_mutex);
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const double eta = d > resumed ? elapsed / (d - resumed) * (count - d) : 0.0;
        eprint("\r  {}/{} runs, {} failed, ETA {:.0f} s   ", d, count, failed_count.load(), eta);
      }
    }
  };
  std::vector<std::thread> pool;
  try {
    for (int j = 0; j < jobs; ++j) pool.emplace_back(worker);
  } catch (const std::system_error& e) {  // EAGAIN: a thread or memory limit
    eprint("scl sweep: could start only {} of {} worker threads ({}); continuing with {}\n", pool.size(),
           jobs, e.what(), std::max<std::size_t>(1, pool.size()));
  }
  if (pool.empty()) worker();  // on this thread
  for (auto& t : pool) t.join();
  if (!globals.quiet && isatty(2)) eprint("\n");
  if (packer && !pack_failed.load()) {
    try {
      packer->finish();
    } catch (const std::exception& e) {
      pack_error(e.what());
    }
  }
  if (pack_failed.load())
    eprint("scl sweep: {}; the finished runs stay as single files in {} (scl sweep --resume --pack packs them)\n",
           pack_failure, dir.string());

  // summary.csv: complete or absent, like every result file.
  const auto summary = dir / "summary.csv";
  int failures = 0, not_run = 0;  // not run: the sweep was interrupted (or a pack failed) first
  std::vector<io::SummaryRow> table;
  for (const auto& row : rows) {
    if (!row.ok) {
      ++(row.error.empty() ? not_run : failures);
      continue;
    }
    table.insert(table.end(), row.stages.begin(), row.stages.end());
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
    eprint("scl sweep: {} runs ({} resumed, {} failed{}), stabilising after the last stage: {}/{}; wrote {}{}\n",
           count, resumed.load(), failures,
           not_run > 0 ? fmt::format(", {} not run: interrupted (--resume runs them)", not_run) : std::string(), stab,
           complete, summary.string(),
           packer && !pack_failed.load()
               ? fmt::format(" and {} ({} runs)", ShardPack::pack_path(dir, base.name).string(), packer->packed())
               : std::string());
  if (pack_failed.load()) return kRunFailure;
  if (stop_flag().load()) return kInterrupted;
  return failures > 0 ? kRunFailure : kOk;
}

}  // namespace

void add_sweep_command(CLI::App& app, Globals& globals) {
  auto args = std::make_shared<SweepArgs>();
  CLI::App* cmd = app.add_subcommand("sweep", "Monte Carlo sweep over seeds, in parallel on this machine");
  cmd->footer("Example: scl sweep msd/curriculum --runs 20 --jobs 2 --out sweep && scl stats sweep");
  cmd->add_option("config", args->config, "config file or built-in name")->required();
  cmd->add_option("--runs", args->runs, "number of runs (seeds first-seed ...)")->required();
  cmd->add_option("--first-seed", args->first_seed, "first seed (default 1)");
  cmd->add_option("--jobs", args->jobs, "parallel runs, 1 to 256 (default: number of cores; at most --runs)");
  cmd->add_option("--max-memory", args->max_memory,
                  "memory limit of the sweep (e.g. 8G; default 2G, capped by ulimit -v/-d): a run estimated above it is "
                  "refused, and fewer runs go in parallel when they would exceed it together");
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--set", args->sets, "override a config value: yaml.path=value (repeatable)");
  cmd->add_option("--record", args->record,
                  "what each run's file keeps, over the config's record: summary (metrics, final kernel, "
                  "gain and model, update history: tens of KB a run), full (every step: MBs a run) or "
                  "decimated:N (the per-step series every N-th step). Default: the config's record:, "
                  "else summary, because a sweep is read for its rates and metrics (summary.csv, scl "
                  "stats), which every level keeps exactly; rerun a seed with scl run for its series");
  cmd->add_option("--compress", args->compress, kCompressHelp);
  cmd->add_option("--shard", args->shard, "run only share i of n (0-based), e.g. 2/4: a contiguous block of the seeds");
  cmd->add_flag("--resume", args->resume, "skip runs whose result file is complete (their metrics are read back)");
  cmd->add_flag("--pack,!--no-pack", args->pack,
                "gather the runs' result files into one run pack, <name>-pack.h5 in --out (each file compressed, "
                "moved in as batches finish; crash-safe, resumable; scl unpack, merge and load_run read it). "
                "Default: off; on in --emit-slurm scripts of 1000 runs or more");
  cmd->add_option("--emit-slurm", args->emit_slurm, "write a Slurm submission script (job array + dependent merge) instead of running");
  cmd->add_option("--slurm-shards", args->slurm_shards, "array tasks (default 4)");
  cmd->add_option("--slurm-time", args->slurm_time, "time limit per task (default 01:00:00)");
  cmd->add_option("--slurm-cpus", args->slurm_cpus, "CPUs per task, also --jobs (default 2)");
  cmd->add_option("--slurm-mem", args->slurm_mem, "memory per task (default 4G)");
  cmd->add_option("--slurm-partition", args->slurm_partition, "partition (default: the cluster's)");
  cmd->add_option("--slurm-merge-time", args->slurm_merge_time,
                  "time limit of the merge job (default: 20 ms a run, at least 00:10:00; 10^6 runs: 05:33:20)");
  cmd->add_option("--slurm-merge-mem", args->slurm_merge_mem,
                  "memory of the merge job (default: 512 MiB + 8 KiB a run; 10^6 runs: 8325M)");
  cmd->callback([args, &globals]() { globals.exit_code = sweep_command(*args, globals); });
}

}  // namespace scl::app
