// End-to-end checks of the scl binary: exit codes, error messages, no partial output,
// reproducibility of result files and of sweeps.
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "bad_corpus.hpp"

#include "scl_process.hpp"

namespace fs = std::filesystem;

namespace {

using scl_test::capture;
using scl_test::Result;
using scl_test::run;
using scl_test::shell;
using scl_test::start_scl;

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("scl-cli-test-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string write_file(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
  return p.string();
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// summary.csv without its wall_seconds column (the one value that changes from run to run).
std::string strip_wall(const std::string& csv) {
  std::stringstream in(csv), out;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (f.size() > 6) f.erase(f.begin() + 6);
    for (const auto& c : f) out << c << ",";
    out << "\n";
  }
  return out.str();
}

const std::string kSource = SCL_SOURCE_DIR;

// The HiMAT example is noise free: policy iteration on all data reaches K* to the accuracy of
// the least-squares solves (measured in docs/own-plant.md).
constexpr double kHimatGainTolerance = 1e-6;

/// 100·x with one decimal, as scl stats prints shares.
std::string fmt_percent(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", 100.0 * x);
  return buf;
}
const std::string kOneMass = kSource + "/configs/msd/one_mass.yaml";

}  // namespace

TEST_CASE("--version and --help", "[apps]") {
  CHECK(run("--version").code == 0);
  CHECK(run("--version").output.find("scl ") != std::string::npos);
  CHECK(run("--help").code == 0);
  CHECK(run("--no-such-flag").code == 2);
}

TEST_CASE("run writes a complete file at --out and nothing else", "[apps]") {
  const auto dir = temp_dir("run");
  const auto out = dir / "r.h5";
  const auto res = run("run " + kOneMass + " --seed 3 --out " + out.string());
  INFO(res.output);
  REQUIRE(res.code == 0);
  CHECK(fs::exists(out));
  CHECK(res.output.find("stage 0 one_mass: stabilising") != std::string::npos);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  CHECK(files == 1);  // no temporary left behind
  CHECK(run("run " + kOneMass + " --quiet --out " + (dir / "q.h5").string()).output.empty());
}

TEST_CASE("same config and seed give identical datasets (h5diff)", "[apps]") {
  const auto dir = temp_dir("repro");
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  const std::string a = (dir / "a.h5").string(), b = (dir / "b.h5").string(), c = (dir / "c.h5").string();
  REQUIRE(run("run " + cfg + " --seed 7 -q --out " + a).code == 0);
  REQUIRE(run("run " + cfg + " --seed 7 -q --out " + b).code == 0);
  REQUIRE(run("run " + cfg + " --seed 8 -q --out " + c).code == 0);
  // Stage attributes hold wall_seconds, which differs run to run; every dataset and the root
  // attributes are compared by h5diff, the rest (shapes, stage attributes) by h5compare.
  CHECK(shell("h5diff -q --exclude-attribute /stages " + a + " " + b) == 0);
  CHECK(shell("h5diff -q " + a + " " + c + " /stages/0/x /stages/0/x") != 0);
  CHECK(shell("/usr/bin/python3 " + kSource + "/scripts/h5compare " + a + " " + b + " > /dev/null") == 0);
  CHECK(shell("/usr/bin/python3 " + kSource + "/scripts/h5compare " + a + " " + c + " > /dev/null") == 1);
}

TEST_CASE("bad input exits 2, names the place, and writes no result", "[apps]") {
  const auto dir = temp_dir("bad");
  const auto out = dir / "out.h5";
  const std::string good = read_file(kOneMass);
  auto variant = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    const auto pos = s.find(from);
    REQUIRE(pos != std::string::npos);
    s.replace(pos, from.size(), to);
    return s;
  };
  struct Case {
    std::string name, yaml, expect;
  };
  const std::vector<Case> cases = {
      {"missing_key", variant("    task:\n", "    tusk_removed: {}\n    x_task:\n"), "stages[0]"},
      {"wrong_type", variant("duration: 50", "duration: fifty"), "stages[0].duration"},
      {"unknown_key", variant("    dt: 0.01", "    dt: 0.01\n    colour: red"), "stages[0].colour"},
      {"negative_dt", variant("dt: 0.01", "dt: -0.01"), "stages[0].dt"},
      {"non_square_A", "stages:\n  - plant: {type: lti, A: [[0, 1, 0], [0, 0, 1]], B: [[0], [1]]}\n"
                       "    task: {errors: [{state: x0, weight: 1}]}\n", "stages[0].plant.A"},
  };
  for (const auto& c : cases) {
    const auto path = write_file(dir / (c.name + ".yaml"), c.yaml);
    const auto res = run("run " + path + " --out " + out.string());
    INFO(c.name << ": " << res.output);
    CHECK(res.code == 2);
    CHECK(res.output.find(c.expect) != std::string::npos);
    CHECK(res.output.find(path + ":") != std::string::npos);  // file:line:col
    CHECK_FALSE(fs::exists(out));
  }
  const auto missing = run("run " + (dir / "nope.yaml").string() + " --out " + out.string());
  CHECK(missing.code == 2);
  CHECK(missing.output.find("nope.yaml") != std::string::npos);
  CHECK_FALSE(fs::exists(out));

  // An output directory that cannot be written: a regular file stands where the directory
  // should be (works as root too).
  write_file(dir / "blocker", "");
  const auto unwritable = run("run " + kOneMass + " --out " + (dir / "blocker" / "r.h5").string());
  CHECK(unwritable.code == 2);
  CHECK(unwritable.output.find("blocker") != std::string::npos);

  CHECK(run("run " + kOneMass + " --set stages[0].dt=-1 --out " + out.string()).code == 2);
  CHECK_FALSE(fs::exists(out));
}

/// CPU seconds (user + system) used by waited-for children so far.
double children_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_CHILDREN, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

TEST_CASE("every config of tests/data/bad: scl run exits 2 within a second, no result", "[apps]") {
  // End to end what tests/config/bad_configs_test.cpp checks in the loader: the whole process,
  // start-up and exit included, per file (issue 7: "each exits 2 within a second"). The second
  // is CPU time of the process (and its shell): wall time also counts the other tests running in
  // parallel on the same cores, and sanitized builds spend ~0.3 s starting and leak-checking.
  // Wall time is only bounded loosely, against a hang.
  constexpr double kMaxCpuSeconds = 1.0;
  constexpr double kMaxWallSeconds = 10.0;
  const auto dir = temp_dir("bad_corpus");
  const auto out = dir / "out.h5";
  const auto corpus = scl::test::bad_corpus(kSource);
  CHECK(corpus.size() >= 40);
  for (const auto& bad : corpus) {
    const fs::path& file = bad.file;
    const std::string& expect = bad.expected;
    const double cpu_before = children_cpu_seconds();
    const auto start = std::chrono::steady_clock::now();
    const auto res = run("run " + file.string() + " --out " + out.string());
    const std::chrono::duration<double> wall = std::chrono::steady_clock::now() - start;
    const double cpu = children_cpu_seconds() - cpu_before;
    INFO(file.string() << " (" << cpu << " s CPU, " << wall.count() << " s wall): " << res.output);
    CHECK(res.code == 2);
    CHECK_FALSE(expect.empty());
    CHECK(res.output.find(expect) != std::string::npos);
    CHECK(cpu < kMaxCpuSeconds);
    CHECK(wall.count() < kMaxWallSeconds);
    CHECK_FALSE(fs::exists(out));
  }
  CHECK(fs::is_empty(dir));  // no temporary, no probe file left
}

TEST_CASE("zero excitation runs without NaN", "[apps]") {
  const auto dir = temp_dir("zero_pe");
  const auto out = dir / "z.h5";
  const auto res = run("run " + kOneMass + " --set 'stages[0].excitation={type: none}' --out " + out.string());
  INFO(res.output);
  CHECK(res.code == 0);
  CHECK(fs::exists(out));
  CHECK(res.output.find("nan") == std::string::npos);
}

TEST_CASE("validate prints a resolved config that validates again", "[apps]") {
  const auto dir = temp_dir("validate");
  const auto res = run("validate " + kOneMass);
  REQUIRE(res.code == 0);
  const auto path = write_file(dir / "resolved.yaml", res.output);
  const auto again = run("validate " + path);
  CHECK(again.code == 0);
  CHECK(again.output == res.output);
}

TEST_CASE("optimum prints K* as JSON", "[apps]") {
  const auto res = run("optimum " + kOneMass);
  REQUIRE(res.code == 0);
  CHECK(res.output.find("\"K\": [[") != std::string::npos);
  CHECK(res.output.find("\"ok\": true") != std::string::npos);
}

TEST_CASE("sweep: one file per run, summary.csv, same results for --jobs 1 and 2", "[apps]") {
  const auto d1 = temp_dir("sweep1"), d2 = temp_dir("sweep2");
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  REQUIRE(run("sweep " + cfg + " --runs 4 --first-seed 5 --jobs 1 -q --out " + d1.string()).code == 0);
  REQUIRE(run("sweep " + cfg + " --runs 4 --first-seed 5 --jobs 2 -q --out " + d2.string()).code == 0);
  const std::string s1 = read_file(d1 / "summary.csv");
  CHECK(s1.rfind("seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds", 0) == 0);
  CHECK(strip_wall(s1) == strip_wall(read_file(d2 / "summary.csv")));
  CHECK(std::count(s1.begin(), s1.end(), '\n') == 5);
  for (int seed = 5; seed < 9; ++seed) {
    const std::string f = "flat_offline-seed" + std::to_string(seed) + ".h5";
    CHECK(fs::exists(d1 / f));
    CHECK(shell("h5diff -q --exclude-attribute /stages " + (d1 / f).string() + " " + (d2 / f).string()) == 0);
  }
}

TEST_CASE("record levels on the command line: run full, sweep summary by default, a bad --record exits 2", "[apps]") {
  const auto dir = temp_dir("record");
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  const auto level = [&](const fs::path& f) {
    return shell("/usr/bin/python3 -c \"import h5py,sys; f=h5py.File(sys.argv[1]); "
                 "print(f.attrs['record_level'], f['stages/0'].attrs['record_every'], "
                 "'x' in f['stages/0'])\" " + f.string() + " > " + (dir / "level.txt").string()) == 0
               ? read_file(dir / "level.txt")
               : std::string("unreadable");
  };
  REQUIRE(run("run " + cfg + " -q --out " + (dir / "full.h5").string()).code == 0);
  CHECK(level(dir / "full.h5") == "full 1 True\n");
  REQUIRE(run("run " + cfg + " -q --record decimated:25 --out " + (dir / "dec.h5").string()).code == 0);
  CHECK(level(dir / "dec.h5") == "decimated 25 True\n");
  REQUIRE(run("run " + cfg + " -q --record summary --out " + (dir / "sum.h5").string()).code == 0);
  CHECK(level(dir / "sum.h5") == "summary 1 False\n");
  CHECK(fs::file_size(dir / "sum.h5") * 10 < fs::file_size(dir / "full.h5"));
  REQUIRE(run("sweep " + cfg + " --runs 2 -q --out " + (dir / "sweep").string()).code == 0);
  CHECK(level(dir / "sweep" / "flat_offline-seed1.h5") == "summary 1 False\n");
  REQUIRE(run("sweep " + cfg + " --runs 1 -q --record full --out " + (dir / "sweepf").string()).code == 0);
  CHECK(level(dir / "sweepf" / "flat_offline-seed1.h5") == "full 1 True\n");
  // The summary level's metrics are the full level's (summary.csv without wall_seconds).
  const auto seed1 = [&](const fs::path& csv) {  // header and seed 1's row (one stage)
    const std::string text = strip_wall(read_file(csv));
    return text.substr(0, text.find('\n', text.find('\n') + 1));
  };
  CHECK(seed1(dir / "sweep" / "summary.csv") == seed1(dir / "sweepf" / "summary.csv"));
  CHECK(run("sweep --help").output.find("else summary") != std::string::npos);
  for (const std::string bad : {"decimated", "decimated:0", "every_10", "sparse"}) {
    INFO(bad);
    const auto res = run("run " + cfg + " --record " + bad + " --out " + (dir / "bad.h5").string());
    CHECK(res.code == 2);
    CHECK(res.output.find("--record: expected full, summary or decimated:N") != std::string::npos);
    CHECK_FALSE(fs::exists(dir / "bad.h5"));
  }
  const auto res = run("run " + cfg + " --set 'stages[0].record=every_10' --out " + (dir / "bad.h5").string());
  CHECK(res.code == 2);
  CHECK(res.output.find("stages[0].record: expected full, summary or {type: decimated, every: N}") !=
        std::string::npos);
  CHECK_FALSE(fs::exists(dir / "bad.h5"));
}

TEST_CASE("sharded sweeps merge to the unsharded summary; stats reads it", "[apps]") {
  const auto root = temp_dir("shards");
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  std::string dirs;
  for (int i = 0; i < 3; ++i) {
    const auto d = root / ("s" + std::to_string(i));
    REQUIRE(run("sweep " + cfg + " --runs 7 --shard " + std::to_string(i) + "/3 -q --out " + d.string()).code == 0);
    dirs += " " + d.string();
  }
  REQUIRE(run("sweep " + cfg + " --runs 7 -q --out " + (root / "all").string()).code == 0);
  const auto merged = run("merge" + dirs + " --out " + (root / "merged").string());
  INFO(merged.output);
  REQUIRE(merged.code == 0);
  CHECK(strip_wall(read_file(root / "merged" / "summary.csv")) == strip_wall(read_file(root / "all" / "summary.csv")));
  CHECK(fs::exists(root / "merged" / "summary.h5"));
  const auto stats = run("stats " + (root / "merged" / "summary.csv").string());
  CHECK(stats.code == 0);
  CHECK(stats.output.find("flat_offline") != std::string::npos);
  CHECK(run("sweep " + cfg + " --runs 3 --shard 3/3 --out " + (root / "bad").string()).code == 2);
}

TEST_CASE("--resume skips complete runs and redoes missing ones", "[apps]") {
  const auto d = temp_dir("resume");
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  REQUIRE(run("sweep " + cfg + " --runs 4 -q --out " + d.string()).code == 0);
  const auto before = fs::last_write_time(d / "flat_offline-seed1.h5");
  fs::remove(d / "flat_offline-seed3.h5");
  write_file(d / "flat_offline-seed4.h5", "not an HDF5 file");  // a corrupt leftover
  const auto res = run("sweep " + cfg + " --runs 4 --resume --out " + d.string());
  INFO(res.output);
  REQUIRE(res.code == 0);
  CHECK(res.output.find("2 resumed") != std::string::npos);
  CHECK(fs::last_write_time(d / "flat_offline-seed1.h5") == before);
  CHECK(fs::exists(d / "flat_offline-seed3.h5"));
  const std::string summary = read_file(d / "summary.csv");
  CHECK(std::count(summary.begin(), summary.end(), '\n') == 5);
}

TEST_CASE("--emit-slurm writes a job array and a dependent merge (run by a stand-in sbatch)", "[apps]") {
  // No Slurm here: a stand-in `sbatch` runs the submitted script at once, once per array index,
  // which checks the emitted script's logic end to end without Slurm (scripts/slurm-test, ctest
  // test `slurm`, submits it to a real single-node Slurm).
  const auto d = temp_dir("slurm");
  const auto bin = d / "bin";
  fs::create_directories(bin);
  write_file(bin / "sbatch",
             "#!/usr/bin/env bash\n"
             "script=$(mktemp); cat > \"$script\"\n"
             "range=$(sed -n 's/^#SBATCH --array=\\([0-9]*\\)-\\([0-9]*\\)$/\\1 \\2/p' \"$script\")\n"
             "if [ -n \"$range\" ]; then set -- $range; for i in $(seq $1 $2); do\n"
             "  SLURM_ARRAY_TASK_ID=$i bash \"$script\" || exit 1; done\n"
             "else bash \"$script\" || exit 1; fi\n"
             "echo 4242\n");
  fs::permissions(bin / "sbatch", fs::perms::owner_all);
  const std::string cfg = kSource + "/configs/msd/flat_offline.yaml";
  const auto out = d / "out";
  REQUIRE(run("sweep " + cfg + " --runs 6 --out " + out.string() + " --emit-slurm " + (d / "submit.sh").string() +
              " --slurm-shards 3").code == 0);
  const std::string script = read_file(d / "submit.sh");
  CHECK(script.find("#SBATCH --array=0-2") != std::string::npos);
  CHECK(script.find("--dependency=afterok:") != std::string::npos);
  CHECK(script.find("--kill-on-invalid-dep=yes") != std::string::npos);
  // The merge job's limits grow with the campaign (20 ms and 8 KiB a run, at least 10 min, 512 MiB).
  CHECK(script.find("#SBATCH --time=00:10:00\n") != std::string::npos);
  CHECK(script.find("#SBATCH --mem=513M\n") != std::string::npos);
  REQUIRE(run("sweep " + cfg + " --runs 1000000 --out " + out.string() + " --emit-slurm " +
              (d / "big.sh").string() + " --slurm-shards 1000").code == 0);
  const std::string big = read_file(d / "big.sh");
  CHECK(big.find("#SBATCH --array=0-999") != std::string::npos);
  CHECK(big.find("#SBATCH --time=05:33:20\n") != std::string::npos);
  CHECK(big.find("#SBATCH --mem=8325M\n") != std::string::npos);
  REQUIRE(run("sweep " + cfg + " --runs 1000000 --out " + out.string() + " --emit-slurm " +
              (d / "big2.sh").string() + " --slurm-merge-time 2-00:00:00 --slurm-merge-mem 16G").code == 0);
  const std::string big2 = read_file(d / "big2.sh");
  CHECK(big2.find("#SBATCH --time=2-00:00:00\n") != std::string::npos);
  CHECK(big2.find("#SBATCH --mem=16G\n") != std::string::npos);
  REQUIRE(shell("PATH=" + bin.string() + ":$PATH bash " + (d / "submit.sh").string() + " > /dev/null 2>&1") == 0);
  REQUIRE(run("sweep " + cfg + " --runs 6 -q --out " + (d / "local").string()).code == 0);
  CHECK(strip_wall(read_file(out / "summary.csv")) == strip_wall(read_file(d / "local" / "summary.csv")));
}

namespace {


/// `scl ARGS` run from `dir` (stdout and stderr).
Result run_in(const fs::path& dir, const std::string& args) {
  return capture("cd '" + dir.string() + "' && " + std::string(SCL_BINARY) + " " + args + " 2>&1");
}

/// `scl ARGS`, its stderr only.
Result run_stderr(const std::string& args) {
  return capture(std::string(SCL_BINARY) + " " + args + " 2>&1 >/dev/null");
}

/// An unstable first-order plant (pole at +5/s) tracking a sinusoid with an expensive input:
/// at γ = 0.8 and dt = 0.01 s (a 0.05 s horizon) the discounted optimum barely acts,
/// ρ(A_d − B_d K*) ≈ e^{0.05} > 1; at γ = 0.9999 it stabilises.
std::string unstable_lti_config(const fs::path& dir, double discount, double duration = 1.0) {
  return write_file(dir / ("unstable_" + std::to_string(discount) + ".yaml"), R"(name: unstable_lti
stages:
  - name: lti
    dt: 0.01
    duration: )" + std::to_string(duration) + R"(
    plant: {type: lti, A: [[5.0]], B: [[1.0]], states: [x0], inputs: [u0]}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 1.0, unit: rad/s}
    agent: {inputs: [u0], algorithm: vi, discount: )" + std::to_string(discount) + R"(}
    task:
      errors:
        - {state: x0, reference: ref, weight: 1}
      input_weight: 100
    initial_state:
      - {states: [x0], range: [-0.1, 0.1]}
)");
}

}  // namespace

TEST_CASE("optimum and validate warn when the discounted K* does not stabilise the plant", "[apps]") {
  const auto dir = temp_dir("discount");
  const std::string bad = unstable_lti_config(dir, 0.8);
  for (const std::string cmd : {"optimum ", "validate "}) {
    const auto res = run(cmd + bad);
    INFO(cmd << res.output);
    CHECK(res.code == 0);
    CHECK(res.output.find("warning: stage 0 (lti): the discounted optimum K* does not stabilise") !=
          std::string::npos);
    CHECK(res.output.find("horizon dt/(1 - gamma) is 0.05 s") != std::string::npos);
  }
  const std::string good = unstable_lti_config(dir, 0.9999);
  for (const std::string cmd : {"optimum ", "validate "}) {
    const auto res = run(cmd + good);
    INFO(cmd << res.output);
    CHECK(res.code == 0);
    CHECK(res.output.find("warning") == std::string::npos);
  }
}

TEST_CASE("no stability warning on any shipped config", "[apps]") {
  int configs = 0;
  for (const auto& e : fs::recursive_directory_iterator(kSource + "/configs")) {
    if (e.path().extension() != ".yaml") continue;
    ++configs;
    for (const std::string cmd : {"optimum ", "validate "}) {
      const Result res = run_stderr(cmd + e.path().string());
      INFO(cmd << e.path() << "\n" << res.output);
      CHECK(res.code == 0);
      CHECK(res.output.empty());  // stderr only: nothing at all
    }
  }
  CHECK(configs >= 9);
}

TEST_CASE("every config under configs/ is built into the binary", "[apps]") {
  const auto dir = temp_dir("embedded");  // no configs/ here: names resolve to built-ins only
  const fs::path configs = kSource + "/configs";
  int count = 0;
  for (const auto& e : fs::recursive_directory_iterator(configs)) {
    if (e.path().extension() != ".yaml") continue;
    const std::string name = fs::relative(e.path(), configs).replace_extension().string();
    const auto built_in = run_in(dir, "validate " + name);
    const auto file = run("validate " + e.path().string());
    INFO(name << "\n" << built_in.output);
    CHECK(built_in.code == 0);
    CHECK(built_in.output == file.output);  // the text built in is the file's
    ++count;
  }
  CHECK(count >= 9);
}

TEST_CASE("a diverged stage is marked diverged in summary.csv and the summary line", "[apps]") {
  const auto dir = temp_dir("diverged");
  const std::string cfg = unstable_lti_config(dir, 0.8, 20.0);
  const auto res = run("run " + cfg + " --out " + (dir / "r.h5").string());
  INFO(res.output);
  REQUIRE(res.code == 0);
  CHECK(res.output.find(" DIVERGED at t=") != std::string::npos);
  CHECK(res.output.find("beyond divergence_limit = 1e+06") != std::string::npos);
  // A lower limit ends the stage sooner; the limit is a config value.
  const auto low = run("run " + cfg + " --set 'stages[0].divergence_limit=10' --out " +
                       (dir / "low.h5").string());
  INFO(low.output);
  REQUIRE(low.code == 0);
  CHECK(low.output.find("beyond divergence_limit = 10 ") != std::string::npos);
  const auto sim_of = [](const std::string& out) {
    const auto at = out.find("DIVERGED at t=");
    return at == std::string::npos ? -1.0 : std::stod(out.substr(at + 14));
  };
  CHECK(sim_of(low.output) > 0.0);
  CHECK(sim_of(low.output) < sim_of(res.output));
  REQUIRE(run("sweep " + cfg + " --runs 2 -q --out " + (dir / "s").string()).code == 0);
  const std::string csv = read_file(dir / "s" / "summary.csv");
  INFO(csv);
  std::stringstream in(csv);
  std::string header, line;
  std::getline(in, header);
  CHECK(header ==
        "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,"
        "fss_unfiltered,fss_certified,diverged,sim_time,updates_accepted,rejected_rank_deficient,"
        "rejected_ill_conditioned,rejected_non_finite,rejected_singular_H_uu,"
        "rejected_indefinite_H_uu,filter_approve,filter_suggest,filter_backup,filter_last_resort,"
        "cost_suboptimality,config");
  int rows = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    REQUIRE(f.size() == 24);
    CHECK(f[10] == "1");                 // diverged
    CHECK(std::stod(f[11]) < 20.0);     // sim_time: the stage ended early
    CHECK(std::stod(f[11]) > 0.0);
    ++rows;
  }
  CHECK(rows == 2);
  const auto stats = run("stats " + (dir / "s").string());
  INFO(stats.output);
  CHECK(stats.code == 0);
  CHECK(stats.output.find("diverged") != std::string::npos);
  // The merged summary keeps the columns.
  REQUIRE(run("merge " + (dir / "s").string() + " --out " + (dir / "m").string()).code == 0);
  CHECK(strip_wall(read_file(dir / "m" / "summary.csv")) == strip_wall(csv));
}

TEST_CASE("quadrotor curriculum at the authors' dt = 0.005 s: the all-data estimator learns K*",
          "[apps]") {
  // Issue 16: with the thesis' per-epoch estimator every update of every stage is rejected at
  // this step (rank-deficient or ill-conditioned epochs); on all the data each stage's VI/PI
  // iterate is exact again.
  const auto dir = temp_dir("quad-dt");
  const std::string base = "run " + kSource + "/configs/quadrotor/curriculum.yaml --seed 1 " +
                           "--set defaults.dt=0.005 --out ";
  const auto all_data = run(base + (dir / "a.h5").string() + " --set defaults.agent.estimator=all_data");
  const auto epoch = run(base + (dir / "e.h5").string());
  REQUIRE(all_data.code == 0);
  REQUIRE(epoch.code == 0);
  // The four learning stages' summary lines: "gain_error=<x>" and "updates=<accepted>/<all>".
  const auto values = [](const std::string& out, const std::string& key) {
    std::vector<std::string> v;
    for (std::size_t at = out.find(key); at != std::string::npos; at = out.find(key, at + 1))
      v.push_back(out.substr(at + key.size(), out.find(' ', at) - at - key.size()));
    return v;
  };
  const auto errors = values(all_data.output, "gain_error=");
  const auto epoch_updates = values(epoch.output, "updates=");
  REQUIRE(errors.size() == 5);
  REQUIRE(epoch_updates.size() == 5);
  for (int s = 0; s < 4; ++s) {
    INFO("stage " << s << "\n" << all_data.output << "\n" << epoch.output);
    CHECK(std::stod(errors[static_cast<std::size_t>(s)]) < 1e-6);
    CHECK(epoch_updates[static_cast<std::size_t>(s)].rfind("0/", 0) == 0);  // none accepted
  }
  // Why: every epoch update is rejected, and the summary line says so and what to change.
  INFO(epoch.output);
  CHECK(epoch.output.find("advice: ") != std::string::npos);
  CHECK(epoch.output.find("kernel updates were rejected; ") != std::string::npos);
  CHECK(epoch.output.find("ill-conditioned regressors") != std::string::npos);
  CHECK(epoch.output.find("use agent.estimator: all_data") != std::string::npos);
  CHECK(all_data.output.find("advice: ") == std::string::npos);
  CHECK(all_data.output.find("(rejected: ") != std::string::npos);  // a few, at the start
}

TEST_CASE("the summary line counts rejected updates by reason and says what to change", "[apps]") {
  const auto dir = temp_dir("rejected");
  // No excitation: the learner's regressors lack the input directions.
  const auto none = run("run " + kOneMass + " --set 'stages[0].excitation={type: none}' --out " +
                        (dir / "none.h5").string());
  INFO(none.output);
  REQUIRE(none.code == 0);
  CHECK(none.output.find("(rejected: ") != std::string::npos);
  CHECK(none.output.find(" rank-deficient") != std::string::npos);
  CHECK(none.output.find("advice: ") != std::string::npos);
  CHECK(none.output.find("the stage has no excitation") != std::string::npos);
  // Weak excitation (1e-9 N against the thesis' 1.5 N) is told to raise it.
  const auto weak = run("run " + kOneMass + " --set 'stages[0].excitation.std=1e-9' --out " +
                        (dir / "weak.h5").string());
  INFO(weak.output);
  CHECK(weak.output.find("advice: ") != std::string::npos);
  CHECK(weak.output.find("raise the excitation") != std::string::npos);
  // A stage shorter than one epoch attempts no update, and is told so.
  const auto shorter = run("run " + kOneMass + " --set 'stages[0].duration=0.4' --out " +
                           (dir / "short.h5").string());
  INFO(shorter.output);
  REQUIRE(shorter.code == 0);
  CHECK(shorter.output.find("updates=0/0") != std::string::npos);
  CHECK(shorter.output.find("advice: no kernel update was attempted: the first comes after 45 "
                            "steps, the stage had 40") != std::string::npos);
  // The shipped one_mass learns: no advice.
  const auto ok = run("run " + kOneMass + " --out " + (dir / "ok.h5").string());
  CHECK(ok.output.find("advice") == std::string::npos);
}

TEST_CASE("stats reports the filter's certified share per stage with an interval", "[apps]") {
  const auto dir = temp_dir("certified");
  REQUIRE(run("sweep msd/safe_curriculum --runs 3 --jobs 1 -q --out " + dir.string()).code == 0);
  // The filter columns of summary.csv, summed per stage.
  std::ifstream in(dir / "summary.csv");
  std::string line;
  std::getline(in, line);
  std::int64_t active[3] = {0, 0, 0}, certified[3] = {0, 0, 0};
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    REQUIRE(f.size() == 24);
    const int stage = std::stoi(f[1]);
    const std::int64_t modes[4] = {std::stoll(f[18]), std::stoll(f[19]), std::stoll(f[20]),
                                   std::stoll(f[21])};
    active[stage] += modes[0] + modes[1] + modes[2] + modes[3];
    certified[stage] += modes[0] + modes[1];
    CHECK(std::stoll(f[7]) == modes[1] + modes[2] + modes[3]);  // interventions
  }
  const auto stats = run("stats " + dir.string());
  INFO(stats.output);
  REQUIRE(stats.code == 0);
  CHECK(stats.output.find("certified [95% CI]") != std::string::npos);
  for (int s = 0; s < 3; ++s) {
    REQUIRE(active[s] > 0);  // SHERPA decides in every stage
    const std::string share =
        fmt_percent(static_cast<double>(certified[s]) / static_cast<double>(active[s]));
    CHECK(stats.output.find(" " + std::to_string(active[s]) + " ") != std::string::npos);
    CHECK(stats.output.find(share + "% [") != std::string::npos);
  }
}

TEST_CASE("policy iteration from the open loop of an unstable plant is warned about; a stated "
          "stabilising gain starts it safely",
          "[apps]") {
  const auto dir = temp_dir("initial_policy");
  // ẋ = x + u (unstable), regulation, γ = 0.999 at dt = 0.01 (K* stabilises).
  const auto config = [&](const std::string& name, const std::string& policy) {
    return write_file(dir / (name + ".yaml"), "name: " + name + R"(
stages:
  - name: lti
    dt: 0.01
    duration: 5
    plant: {type: lti, A: [[1.0]], B: [[1.0]], states: [x0], inputs: [u0]}
    agent: {algorithm: pi, discount: 0.999, sample_factor: 3)" + policy + R"(}
    task:
      errors:
        - {state: x0, weight: 1}
    initial_state:
      - {states: [x0], range: [-1, 1]}
)");
  };
  const std::string open_loop = config("open_loop", "");
  const std::string given = config("given", ", initial_policy: {type: gain, K: [[3]]}");
  const std::string too_weak = config("too_weak", ", initial_policy: {type: gain, K: [[0.5]]}");
  const std::string prior =
      config("prior", ", initial_policy: {type: prior_model, A: [[1.3]], B: [[0.8]]}");
  for (const std::string cmd : {"validate ", "optimum "}) {
    const Result warned = run_stderr(cmd + open_loop);
    INFO(cmd << warned.output);
    CHECK(warned.code == 0);
    CHECK(warned.output.find("policy iteration starts from K0 = 0 (H0 = I)") != std::string::npos);
    CHECK(warned.output.find("agent.initial_policy") != std::string::npos);
    CHECK(run_stderr(cmd + given).output.empty());
    CHECK(run_stderr(cmd + prior).output.empty());
    const Result weak = run_stderr(cmd + too_weak);
    CHECK(weak.output.find("the stated agent.initial_policy does not stabilise the true plant") !=
          std::string::npos);
  }
  // Measurement noise with the model-free least-squares learner is warned about; the same stage
  // with the model-based learner or 2SLS is not.
  const std::string noisy = write_file(dir / "noisy.yaml", R"(name: noisy
defaults:
  noise: {std: 0.001}
stages:
  - name: lti
    dt: 0.01
    duration: 5
    plant: {type: lti, A: [[1.0]], B: [[1.0]], states: [x0], inputs: [u0]}
    agent: {discount: 0.999, initial_policy: {type: gain, K: [[3]]}}
    task:
      errors:
        - {state: x0, weight: 1}
)");
  for (const std::string cmd : {"validate ", "optimum "}) {
    const Result warned = run_stderr(cmd + noisy);
    INFO(cmd << warned.output);
    CHECK(warned.code == 0);
    CHECK(warned.output.find("stage 0 (lti): measurement noise (noise.std up to 0.001) with the "
                             "model-free least-squares estimator") != std::string::npos);
    CHECK(warned.output.find("agent.algorithm: model_based") != std::string::npos);
    CHECK(run_stderr(cmd + noisy + " --set 'stages[0].agent.algorithm=model_based'").output.empty());
    CHECK(run_stderr(cmd + noisy + " --set 'stages[0].agent.instrument=lagged_2sls'").output.empty());
  }
  // The resolved config keeps the start and loads back to the same config.
  const auto resolved = run("validate " + given);
  CHECK(resolved.output.find("initial_policy: {type: gain, inputs: [u0], states: [x0], K: [[3]]}") !=
        std::string::npos);
  // From the stated gain the run learns K* without diverging.
  for (const std::string& cfg : {given, prior}) {
    const auto res = run("run " + cfg + " --out " + (dir / "r.h5").string());
    INFO(cfg << "\n" << res.output);
    REQUIRE(res.code == 0);
    CHECK(res.output.find("DIVERGED") == std::string::npos);
    CHECK(res.output.find(": stabilising") != std::string::npos);
    const auto at = res.output.find("gain_error=");
    REQUIRE(at != std::string::npos);
    CHECK(std::stod(res.output.substr(at + 11)) < 1e-6);
    CHECK(res.output.find("initial policy: ") != std::string::npos);  // the log says where H0 came from
  }
}

TEST_CASE("the HiMAT aircraft example learns K* online from its prior model", "[apps]") {
  const auto dir = temp_dir("himat");
  const Result optimum = run_stderr("optimum aircraft/himat_pitch");
  CHECK(optimum.code == 0);
  CHECK(optimum.output.empty());  // K* stabilises, the prior's gain too: no warning
  const auto res = run("run aircraft/himat_pitch --out " + (dir / "h.h5").string());
  INFO(res.output);
  REQUIRE(res.code == 0);
  CHECK(res.output.find("DIVERGED") == std::string::npos);
  CHECK(res.output.find("himat_pitch: stabilising") != std::string::npos);
  const auto at = res.output.find("gain_error=");
  REQUIRE(at != std::string::npos);
  CHECK(std::stod(res.output.substr(at + 11)) < kHimatGainTolerance);
}
