// scl bench: simulated seconds per wall second on one thread, measured in this run, for the
// built-in benchmark configs, with HDF5 recording on (and off, for the ratio).
#include <fmt/format.h>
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
  const char* config;
  double authors_rate;  ///< simulated s per wall s of the authors' Python code on this machine (issue figures)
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

}  // namespace

void add_bench_command(CLI::App& app, Globals& globals) {
  auto repeats = std::make_shared<int>(5);
  CLI::App* cmd = app.add_subcommand("bench", "benchmark: simulated seconds per wall second, one thread");
  cmd->add_option("--repeats", *repeats, "timed repetitions per case (median reported)");
  cmd->callback([repeats, &globals]() {
    const std::vector<BenchCase> cases = {{"msd/flat_online", 2.3},
                                          {"msd/curriculum", 7.0},
                                          {"msd/curriculum_noise", 7.0},
                                          {"msd/safe_curriculum", 0.33}};
    const auto dir = std::filesystem::temp_directory_path() / fmt::format("scl-bench-{}", ::getpid());
    std::filesystem::create_directories(dir);
    fmt::print("{:<22} {:>8} {:>12} {:>14} {:>14} {:>10} {:>12}\n", "case", "sim [s]", "wall [ms]",
               "sim-s/wall-s", "no-record", "rec cost", "vs authors");
    std::vector<double> filter_cost;  // wall time without and with the filter, same task
    for (const auto& c : cases) {
      const auto spec = load_spec(c.config, {}, std::nullopt);
      std::vector<double> with_io, without_io;
      for (int r = 0; r < std::max(1, *repeats); ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        const auto record = experiment::run(spec, kVersion);
        const auto t1 = std::chrono::steady_clock::now();
        io::write_hdf5(record, (dir / "bench.h5").string());
        const auto t2 = std::chrono::steady_clock::now();
        without_io.push_back(std::chrono::duration<double>(t1 - t0).count());
        with_io.push_back(std::chrono::duration<double>(t2 - t0).count());
      }
      const double sim = simulated_seconds(spec);
      const double w = median(with_io), wo = median(without_io);
      if (std::string(c.config) == "msd/curriculum_noise" || std::string(c.config) == "msd/safe_curriculum")
        filter_cost.push_back(w);
      fmt::print("{:<22} {:>8.1f} {:>12.2f} {:>14.0f} {:>14.0f} {:>9.2f}x {:>11.0f}x\n", c.config, sim,
                 1e3 * w, sim / w, sim / wo, w / wo, (sim / w) / c.authors_rate);
    }
    fmt::print("(sim-s/wall-s with HDF5 recording on; 'vs authors' divides by the authors' Python "
               "figure quoted in the issue, not measured here)\n");
    if (filter_cost.size() == 2)
      fmt::print("safety filter cost: msd/safe_curriculum takes {:.2f}x the wall time of msd/curriculum_noise\n",
                 filter_cost[1] / filter_cost[0]);
    std::filesystem::remove_all(dir);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
