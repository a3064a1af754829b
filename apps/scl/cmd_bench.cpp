// scl bench: simulated seconds per wall second on one thread, measured in this run, for the
// built-in benchmark configs, with HDF5 recording on (and off, for the ratio). Each case runs
// `--seeds` seeds back to back; the median over `--repeats` repetitions is reported, as wall
// time and as this thread's CPU time (the latter is what a loaded machine does not distort).
// The repetitions are interleaved (repetition r runs every case once) so that a change in the
// machine's load affects every case alike and the ratios stay comparable.
// Two costs of the safety layer are printed: SHERPA alone (the safe curriculum against the same
// config with `safety: none`, its `sysid:` section still identifying the plant), and SHERPA with
// its identifier (against `safety: none`, where the identifier is off as well).
// `--set` overrides apply to the msd/safe_curriculum cases only (e.g. a SHERPA option, to
// measure its cost). The quadrotor safe curriculum with value iteration
// (quadrotor/safe_curriculum_vi) runs with interval and with zonotope sets, and the ratio of the
// two (and of the MSD safe curriculum's) is printed.
// `--profile` then runs every case once more (each seed once) with the stage runner's per-part
// timers on and prints, per case, the time per simulated step of each part: environment, agent
// (act and cost; observe without and with an attempted update), identifier (and its handoff of
// the model to the filter), filter (decision, search, propagation), recorder, set-up, the
// record's finish and the HDF5 write. The profiled run reads the clock about ten times a step;
// its total is printed against the unprofiled median so the overhead is visible.
#include <fmt/format.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "commands.hpp"
#include "common.hpp"
#include "experiment/run.hpp"
#include "io/hdf5_writer.hpp"
#include "scl/version.hpp"

namespace scl::app {

namespace {

struct BenchCase {
  const char* label;
  const char* config;
  std::vector<std::string> sets;
  double authors_rate;  ///< simulated s per wall s of the authors' Python code (issue figures; 0:
                        ///< none)
};

double simulated_seconds(const experiment::RunSpec& spec) {
  double s = 0.0;
  for (const auto& st : spec.stages) s += st.duration * st.episodes;
  return s;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Timing {
  double wall{0.0}, cpu{0.0}, wall_no_io{0.0};
};

// One case's profile table: µs per simulated step of each part, its share of the total, how
// often it ran and µs per call.
void print_profile(const char* label, const experiment::StageProfile& p, double write_s,
                   double total_s, double unprofiled_s, int seeds) {
  using P = experiment::StageProfile;
  const double steps = static_cast<double>(std::max<std::int64_t>(1, p.steps));
  fmt::print(
      "\n{} ({} seeds, {} steps): profiled {:.2f} us/step, unprofiled median {:.2f} us/step\n",
      label, seeds, p.steps, 1e6 * total_s / steps, 1e6 * unprofiled_s / steps);
  fmt::print("  {:<38} {:>9} {:>7} {:>9} {:>10}\n", "part", "us/step", "share", "calls", "us/call");
  double accounted = 0.0;
  // calls < 0: not counted (the part runs about once a step).
  const auto row = [&](const std::string& name, double sec, std::int64_t calls, bool top) {
    if (top) accounted += sec;
    const std::string c = calls >= 0 ? fmt::format("{}", calls) : "";
    const std::string per =
        calls > 0 ? fmt::format("{:.2f}", 1e6 * sec / static_cast<double>(calls)) : "";
    fmt::print("  {:<38} {:>9.3f} {:>6.1f}% {:>9} {:>10}\n", name, 1e6 * sec / steps,
               100.0 * sec / total_s, c, per);
  };
  const auto part = [&](P::Part i) { return p.seconds[i]; };
  const auto calls = [&](P::Part i) { return p.calls[i]; };
  row("environment", part(P::kEnvironment), -1, true);
  row("agent act + cost", part(P::kAgentAct), -1, true);
  row("agent statistics (observe, no update)", part(P::kAgentStatistics),
      calls(P::kAgentStatistics), true);
  row("agent updates (observe, attempted)", part(P::kAgentUpdate), calls(P::kAgentUpdate), true);
  row("identifier (observe and solve)", part(P::kIdentifier) - p.handoff_seconds,
      calls(P::kIdentifier), true);
  row(fmt::format("model handoff ({} model gains)", p.model_gains), p.handoff_seconds, p.handoffs,
      true);
  const double search = p.filter.search_seconds, prop = p.filter.propagation_seconds;
  row("filter", part(P::kFilter), -1, true);
  row("  decision (outside searches)", part(P::kFilter) - search, -1, false);
  row("  search (outside propagation)", search - prop, p.filter.searches, false);
  row("  propagation (successors, projections)", prop, p.filter.projections, false);
  row("recorder (in the loop)", part(P::kRecorder), -1, true);
  row("set-up (per stage)", part(P::kSetup), calls(P::kSetup), true);
  row("record finish (per stage)", part(P::kFinish), calls(P::kFinish), true);
  row("HDF5 write (per run)", write_s, seeds, true);
  row("rest (run loop, between stages)", total_s - accounted, -1, false);
  row("total", total_s, -1, false);
}

}  // namespace

void add_bench_command(CLI::App& app, Globals& globals) {
  auto repeats = std::make_shared<int>(3);
  auto seeds = std::make_shared<int>(5);
  auto sets = std::make_shared<std::vector<std::string>>();
  auto profile = std::make_shared<bool>(false);
  CLI::App* cmd =
      app.add_subcommand("bench", "benchmark: simulated seconds per wall second, one thread");
  cmd->footer("Example: scl bench --repeats 3 --seeds 2 --profile");
  cmd->add_option("--repeats", *repeats, "timed repetitions per case (median reported)")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--seeds", *seeds, "seeds per case, run back to back (1..N)")
      ->check(CLI::Range(1, 1000));
  cmd->add_option(
      "--set", *sets,
      "override a value of the msd/safe_curriculum cases (yaml.path=value, repeatable), "
      "applied before each case's own overrides");
  cmd->add_flag("--profile", *profile,
                "then run every case once more with per-part timers and print where the time goes");
  cmd->callback([repeats, seeds, sets, profile, &globals]() {
    std::vector<BenchCase> cases = {
        {"msd/flat_online", "msd/flat_online", {}, 2.3},
        {"msd/curriculum", "msd/curriculum", {}, 7.0},
        {"msd/curriculum_noise", "msd/curriculum_noise", {}, 7.0},
        {"msd/safe_curriculum", "msd/safe_curriculum", {}, 0.33},
        {"  filter off, sysid on",
         "msd/safe_curriculum",
         {"defaults.safety={type: none}", "defaults.sysid.enabled=true"},
         0.0},
        {"  filter and sysid off", "msd/safe_curriculum", {"defaults.safety={type: none}"}, 0.0},
        {"  zonotope sets", "msd/safe_curriculum", {"defaults.safety.sets=zonotope"}, 0.0},
        {"quadrotor/safe VI", "quadrotor/safe_curriculum_vi", {}, 0.0},
        {"  zonotope sets",
         "quadrotor/safe_curriculum_vi",
         {"stages[1].safety.sets=zonotope", "stages[2].safety.sets=zonotope"},
         0.0}};
    const auto dir =
        std::filesystem::temp_directory_path() / fmt::format("scl-bench-{}", ::getpid());
    std::filesystem::create_directories(dir);
    fmt::print("{} seeds per case, median of {} repetitions, one thread\n", *seeds, *repeats);
    fmt::print("{:<22} {:>8} {:>11} {:>13} {:>13} {:>11} {:>9} {:>11}\n", "case", "sim [s]",
               "wall [ms]", "sim-s/wall-s", "sim-s/cpu-s", "no-record", "rec cost", "vs authors");
    for (auto& c : cases)
      if (std::string(c.config) == "msd/safe_curriculum")
        c.sets.insert(c.sets.begin(), sets->begin(), sets->end());
    if (!sets->empty()) {
      fmt::print("overrides of the msd/safe_curriculum cases:");
      for (const auto& s : *sets) fmt::print(" --set {}", s);
      fmt::print("\n");
    }
    std::vector<experiment::RunSpec> specs;
    for (const auto& c : cases) specs.push_back(load_spec(c.config, c.sets, std::nullopt));
    const auto n_cases = cases.size();
    std::vector<std::vector<double>> wall(n_cases), cpu(n_cases), wall_no_io(n_cases);
    for (int r = 0; r < *repeats; ++r) {
      for (std::size_t ci = 0; ci < n_cases; ++ci) {
        auto& spec = specs[ci];
        double w = 0.0, u = 0.0, wo = 0.0;
        for (int s = 1; s <= *seeds; ++s) {
          spec.seed = static_cast<std::uint64_t>(s);
          const double c0 = thread_cpu_seconds();
          const auto t0 = std::chrono::steady_clock::now();
          const auto record = experiment::run(spec, kVersion);
          const auto t1 = std::chrono::steady_clock::now();
          io::write_hdf5(record, (dir / "bench.h5").string());
          const auto t2 = std::chrono::steady_clock::now();
          u += thread_cpu_seconds() - c0;
          wo += std::chrono::duration<double>(t1 - t0).count();
          w += std::chrono::duration<double>(t2 - t0).count();
        }
        wall[ci].push_back(w);
        cpu[ci].push_back(u);
        wall_no_io[ci].push_back(wo);
      }
    }
    std::vector<Timing> timings;
    for (std::size_t ci = 0; ci < n_cases; ++ci) {
      const auto& c = cases[ci];
      const Timing t{median(wall[ci]), median(cpu[ci]), median(wall_no_io[ci])};
      timings.push_back(t);
      const double sim = simulated_seconds(specs[ci]) * *seeds;
      const std::string authors =
          c.authors_rate > 0 ? fmt::format("{:.0f}x", (sim / t.wall) / c.authors_rate) : "";
      fmt::print("{:<22} {:>8.0f} {:>11.1f} {:>13.0f} {:>13.0f} {:>11.0f} {:>8.2f}x {:>11}\n",
                 c.label, sim, 1e3 * t.wall, sim / t.wall, sim / t.cpu, sim / t.wall_no_io,
                 t.wall / t.wall_no_io, authors);
    }
    fmt::print(
        "(sim-s/wall-s with HDF5 recording on; 'vs authors' divides by the authors' Python "
        "figure quoted in the issue, not measured here)\n");
    const Timing& with = timings[3];
    const Timing& sysid_only = timings[4];
    const Timing& neither = timings[5];
    fmt::print(
        "SHERPA cost: msd/safe_curriculum takes {:.2f}x the wall time ({:.2f}x the CPU time) of "
        "the same "
        "config with the filter off and its identifier still on\n",
        with.wall / sysid_only.wall, with.cpu / sysid_only.cpu);
    fmt::print(
        "SHERPA + identifier cost: {:.2f}x the wall time ({:.2f}x the CPU time) of the same config "
        "with "
        "both off (the identifier alone: {:.2f}x)\n",
        with.wall / neither.wall, with.cpu / neither.cpu, sysid_only.wall / neither.wall);
    // Interval against zonotope projections, measured in this run (issue 17).
    const Timing& msd_zono = timings[6];
    const Timing& quad_int = timings[7];
    const Timing& quad_zono = timings[8];
    fmt::print(
        "zonotope sets cost: msd/safe_curriculum {:.2f}x the wall time ({:.2f}x the CPU time) of "
        "interval sets; quadrotor/safe_curriculum_vi {:.2f}x ({:.2f}x)\n",
        msd_zono.wall / with.wall, msd_zono.cpu / with.cpu, quad_zono.wall / quad_int.wall,
        quad_zono.cpu / quad_int.cpu);
    if (*profile) {
      fmt::print(
          "\nprofile: one more pass per case (each seed once), per-part steady-clock timers on\n");
      for (std::size_t ci = 0; ci < n_cases; ++ci) {
        auto& spec = specs[ci];
        experiment::StageProfile prof;
        experiment::RunOptions options;
        options.profile = &prof;
        double write_s = 0.0, total_s = 0.0;
        for (int s = 1; s <= *seeds; ++s) {
          spec.seed = static_cast<std::uint64_t>(s);
          const auto t0 = std::chrono::steady_clock::now();
          const auto record = experiment::run(spec, kVersion, options);
          const auto t1 = std::chrono::steady_clock::now();
          io::write_hdf5(record, (dir / "bench.h5").string());
          const auto t2 = std::chrono::steady_clock::now();
          write_s += std::chrono::duration<double>(t2 - t1).count();
          total_s += std::chrono::duration<double>(t2 - t0).count();
        }
        print_profile(cases[ci].label, prof, write_s, total_s, timings[ci].wall, *seeds);
      }
    }
    std::filesystem::remove_all(dir);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
