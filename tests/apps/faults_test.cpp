// Faults a long or hostile run meets: interruption, a vanished output directory, numerical
// trouble. Each must end in a reported error or a valid (possibly partial) file, never a crash.
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <functional>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>

#include "scl_process.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kSource = SCL_SOURCE_DIR;

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("scl-faults-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

using scl_test::start_scl;

/// Waits for `pid`; returns its exit code, or 128 + the signal that ended it.
int wait_exit_code(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// Starts scl with `args` (stderr to `log`), sends `sig` after `delay`, returns the exit code.
int run_and_signal(const std::vector<std::string>& args, int sig, std::chrono::milliseconds delay,
                   const fs::path& log, const std::function<void()>& during = {}) {
  const pid_t pid = start_scl(args, log, "w");
  std::this_thread::sleep_for(delay);
  if (during) during();
  if (sig != 0) kill(pid, sig);
  return wait_exit_code(pid);
}

/// Runs scl with `args` to completion, stderr appended to `log`; `child` runs in the child
/// before exec (e.g. setrlimit). Returns the exit code, or 128 + the signal that ended it.
int spawn(const std::vector<std::string>& args, const fs::path& log,
          const std::function<void()>& child = {}) {
  return wait_exit_code(start_scl(args, log, "a", child));
}

/// The child's RLIMIT_FSIZE: writes beyond `bytes` fail as on a full disk. SIGXFSZ keeps its
/// default action (terminate): scl must ignore it itself.
std::function<void()> file_size_limit(rlim_t bytes) {
  return [bytes] {
    const rlimit limit{bytes, bytes};
    if (setrlimit(RLIMIT_FSIZE, &limit) != 0) _exit(126);
  };
}

/// Names in `dir` (not recursive).
std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.insert(e.path().filename().string());
  return out;
}

bool has_temporary(const fs::path& dir) {
  for (const auto& name : entries(dir))
    if (name.find(".tmp.") != std::string::npos) return true;
  return false;
}

/// Seeds listed in a summary.csv.
std::set<std::string> summary_seeds(const fs::path& csv) {
  std::ifstream in(csv);
  std::set<std::string> seeds;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line))
    if (!line.empty()) seeds.insert(line.substr(0, line.find(',')));
  return seeds;
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int h5attr(const fs::path& file, const std::string& expr) {
  // Evaluates a Python boolean expression over the open file `f`; 0 if true.
  const std::string cmd = "/usr/bin/python3 -c \"import h5py,sys; f=h5py.File('" + file.string() +
                          "','r'); sys.exit(0 if (" + expr + ") else 1)\"";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A run long enough to interrupt: the safe curriculum with 3000 s stages (SHERPA makes it take
// seconds while the record stays small).
const std::vector<std::string> kLongRun = {"run", kSource + "/configs/msd/safe_curriculum.yaml", "-q",
                                           "--set", "defaults.duration=3000"};

}  // namespace

TEST_CASE("SIGINT, SIGTERM and SIGHUP leave a valid file marked incomplete", "[apps][faults]") {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {  // SIGHUP: a dropped ssh session
    const auto dir = temp_dir("signal" + std::to_string(sig));
    const auto out = dir / "r.h5";
    auto args = kLongRun;
    args.push_back("--out");
    args.push_back(out.string());
    const int code = run_and_signal(args, sig, std::chrono::milliseconds(700), dir / "log");
    INFO(read(dir / "log"));
    CHECK(code == 130);
    REQUIRE(fs::exists(out));
    CHECK(h5attr(out, "f.attrs['complete'] == 0") == 0);
    CHECK(h5attr(out, "f['stages/%d' % (f.attrs['stage_count'] - 1)].attrs['steps'] < 300000") == 0);
    CHECK(h5attr(out, "f['stages/0/x'].shape[0] == f['stages/0'].attrs['steps']") == 0);
    // Streamed (issue 25): chunked series, written as the run went.
    CHECK(h5attr(out, "f['stages/0/x'].chunks is not None and f['stages/0/safety/mode'].compression == 'gzip'") == 0);
    int files = 0;
    for (const auto& e : fs::directory_iterator(dir)) files += e.path().extension() == ".h5";
    CHECK(files == 1);
  }
}

TEST_CASE("SIGINT at every record level leaves a valid file marked incomplete", "[apps][faults]") {
  const std::pair<std::string, std::string> levels[] = {
      {"decimated:7", "s.attrs['record_level'] == 'decimated' and s['x'].shape[0] == -(-s.attrs['steps'] // 7)"},
      {"summary", "s.attrs['record_level'] == 'summary' and 'x' not in s and 't' in s['kernel']"}};
  for (const auto& [level, shape] : levels) {
    const auto dir = temp_dir("signal-" + level.substr(0, 3));
    const auto out = dir / "r.h5";
    auto args = kLongRun;
    for (const std::string& a : {std::string("--record"), level, std::string("--out"), out.string()})
      args.push_back(a);
    const int code = run_and_signal(args, SIGINT, std::chrono::milliseconds(700), dir / "log");
    INFO(level << ": " << read(dir / "log"));
    CHECK(code == 130);
    REQUIRE(fs::exists(out));
    CHECK(h5attr(out, "f.attrs['complete'] == 0") == 0);
    CHECK(h5attr(out, "[s := f['stages/%d' % (f.attrs['stage_count'] - 1)]] and s.attrs['steps'] < 300000 and " +
                          shape) == 0);
  }
}

TEST_CASE("kill -9 mid-run leaves only a temporary, never taken for a result", "[apps][faults]") {
  // scl run streams into "<out>.tmp.<pid>" and renames at the end: killed, nothing is at `out`.
  const auto dir = temp_dir("kill9");
  const auto out = dir / "r.h5";
  auto args = kLongRun;
  args.push_back("--out");
  args.push_back(out.string());
  CHECK(run_and_signal(args, SIGKILL, std::chrono::milliseconds(700), dir / "log") == 128 + SIGKILL);
  CHECK_FALSE(fs::exists(out));
  CHECK(has_temporary(dir));
  // A sweep killed in its first run (4·10⁶ steps, ~1.3 s each; a full-level 5000 s run took
  // ~1 s before SHA-NI and 0.25 s after, too short to be killed reliably): no result file and no
  // summary.csv, so merge has nothing to take; --resume removes the dead writer's temporary and
  // runs both.
  const auto sweep = dir / "sweep";
  const std::vector<std::string> sweep_args = {"sweep", kSource + "/configs/msd/one_mass.yaml", "--set",
                                               "stages[0].duration=40000", "--record", "summary", "--runs", "2",
                                               "--jobs", "1", "--out", sweep.string()};
  CHECK(run_and_signal(sweep_args, SIGKILL, std::chrono::milliseconds(400), dir / "sweep-log") == 128 + SIGKILL);
  INFO(read(dir / "sweep-log"));
  CHECK(has_temporary(sweep));
  for (const auto& name : entries(sweep))  // no "*.h5": the temporary is "*.h5.tmp.<pid>"
    CHECK_FALSE((name.size() >= 3 && name.compare(name.size() - 3, 3, ".h5") == 0));
  CHECK(spawn({"merge", sweep.string(), "--out", (dir / "merged").string()}, dir / "merge-log") != 0);
  CHECK_FALSE(fs::exists(dir / "merged" / "summary.csv"));
  auto resume = sweep_args;
  resume.push_back("--resume");
  CHECK(spawn(resume, dir / "resume-log") == 0);
  const std::string log = read(dir / "resume-log");
  INFO(log);
  CHECK(log.find("removed 1 temporary file(s)") != std::string::npos);
  CHECK_FALSE(has_temporary(sweep));
  CHECK(summary_seeds(sweep / "summary.csv") == std::set<std::string>{"1", "2"});
  CHECK(spawn({"merge", sweep.string(), "--out", (dir / "merged").string()}, dir / "merge-log") == 0);
}

TEST_CASE("an output directory that vanishes during the run is an error, not a crash", "[apps][faults]") {
  const auto dir = temp_dir("vanish");
  const auto outdir = dir / "out";
  fs::create_directories(outdir);
  auto args = kLongRun;

  args.push_back("--out");
  args.push_back((outdir / "r.h5").string());
  // Remove the directory mid-run, then interrupt so the run tries to write its partial result
  // at once (rather than after the whole run, which takes minutes under sanitizers).
  const int code = run_and_signal(args, SIGTERM, std::chrono::milliseconds(1000), dir / "log", [&] {
    fs::remove_all(outdir);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  });
  const std::string log = read(dir / "log");
  INFO(log);
  CHECK(code == 1);
  CHECK(log.find("r.h5") != std::string::npos);
  CHECK_FALSE(fs::exists(outdir / "r.h5"));
}

TEST_CASE("numerical faults are reported and the run ends cleanly", "[apps][faults]") {
  const auto dir = temp_dir("numeric");
  auto run_config = [&](const std::string& name, const std::string& yaml) {
    const auto cfg = dir / (name + ".yaml");
    std::ofstream(cfg) << yaml;
    const auto out = dir / (name + ".h5");
    const std::string cmd = std::string(SCL_BINARY) + " run " + cfg.string() + " --out " + out.string() +
                            " > " + (dir / (name + ".log")).string() + " 2>&1";
    const int status = std::system(cmd.c_str());
    return std::make_pair(WIFEXITED(status) ? WEXITSTATUS(status) : -1, out);
  };
  SECTION("a DARE without a stabilising solution: reported, the run continues") {
    // The unstable mode x1 is not reachable from the input.
    const auto [code, out] = run_config("unstabilisable",
        "stages:\n  - duration: 1\n    plant: {type: lti, discrete: true, A: [[1.2, 0], [0, 0.5]], B: [[0], [1]]}\n"
        "    task: {errors: [{state: x0, weight: 1}, {state: x1, weight: 1}]}\n");
    INFO(read(dir / "unstabilisable.log"));
    CHECK(code == 0);
    CHECK(h5attr(out, "f['stages/0'].attrs['optimum_ok'] == 0 and 'no optimum' in f['stages/0'].attrs['note']") == 0);
  }
  SECTION("a state that diverges to 1e300: the stage ends early, reported") {
    const auto [code, out] = run_config("diverging",
        "stages:\n  - duration: 100\n    plant: {type: lti, discrete: true, A: [[1e100]], B: [[1]]}\n"
        "    initial_state: [{states: [x0], range: [1, 1]}]\n"
        "    excitation: {type: none}\n    task: {errors: [{state: x0, weight: 1}]}\n");
    INFO(read(dir / "diverging.log"));
    CHECK(code == 0);
    CHECK(h5attr(out, "f['stages/0'].attrs['diverged'] == 1 and f['stages/0'].attrs['steps'] < 10000") == 0);
  }
  SECTION("a user matrix whose discretisation overflows to inf/NaN") {
    const auto [code, out] = run_config("overflow",
        "stages:\n  - duration: 1\n    plant: {type: lti, A: [[1e308]], B: [[1]]}\n"
        "    task: {errors: [{state: x0, weight: 1}]}\n");
    const std::string log = read(dir / "overflow.log");
    INFO(log);
    CHECK((code == 0 || code == 1 || code == 2));
    CHECK((log.find("stage 0") != std::string::npos || log.find("error") != std::string::npos));
  }
}

// A full disk (issue 7): the run reports an error naming the file and exits 1 (a run failure:
// the output directory was writable when the run started), leaves no result and no temporary,
// and keeps a previous result at that path; a sweep records the runs that could not be written
// as failed and exits 1. Never a crash, also when stderr itself is on the full disk.
//
// Two ways to fill the disk: RLIMIT_FSIZE (any user; write(2) fails with EFBIG, as scl ignores
// SIGXFSZ) and, as root where mount(2) is permitted, a 256 KiB tmpfs (ENOSPC).

const std::string kOneMassConfig = kSource + "/configs/msd/one_mass.yaml";  // ~540 KB result
// ~40 KB per result file (full level: the sweep's summary files would not fill the disk).
const std::vector<std::string> kSmallSweep = {"sweep", kOneMassConfig, "--set", "stages[0].duration=1",
                                              "--record", "full"};

TEST_CASE("a full disk (file size limit) is an error, not a crash", "[apps][faults]") {
  const auto dir = temp_dir("fsize");
  constexpr rlim_t kLimit = 16 * 1024;

  SECTION("scl run: exit 1, the file named, nothing written, the previous result kept") {
    const auto out = dir / "r.h5";
    std::ofstream(out) << "previous result";
    const int code = spawn({"run", kOneMassConfig, "--out", out.string()}, dir / "log",
                           file_size_limit(kLimit));
    const std::string log = read(dir / "log");
    INFO(log);
    CHECK(code == 1);
    CHECK(log.find("scl: run failed: " + out.string() + ": cannot write result") != std::string::npos);
    CHECK(log.find("File too large") != std::string::npos);
    CHECK(read(out) == "previous result");
    CHECK_FALSE(has_temporary(dir));
  }

  SECTION("scl sweep: every run that cannot be written is reported failed, exit 1") {
    const auto out = dir / "sweep";
    auto args = kSmallSweep;
    for (const char* a : {"--runs", "3", "--jobs", "2", "--out"}) args.push_back(a);
    args.push_back(out.string());
    const int code = spawn(args, dir / "log", file_size_limit(kLimit));
    const std::string log = read(dir / "log");
    INFO(log);
    CHECK(code == 1);
    for (int seed = 1; seed <= 3; ++seed)
      CHECK(log.find("run seed " + std::to_string(seed) + " failed: " + (out / "one_mass-seed").string() +
                     std::to_string(seed) + ".h5: cannot write result") != std::string::npos);
    CHECK(log.find("3 failed") != std::string::npos);
    // summary.csv (small) was written, without the failed runs.
    CHECK(entries(out) == std::set<std::string>{"summary.csv"});
    CHECK(summary_seeds(out / "summary.csv").empty());
  }

  SECTION("stderr on the full disk too: still exit 1") {
    // The log already holds kLimit bytes, so every diagnostic fails to be written.
    const auto log = dir / "full-log";
    std::ofstream(log) << std::string(kLimit, '.');
    for (const std::string cmd : {"run", "sweep"}) {
      std::vector<std::string> args;
      if (cmd == "run") {
        args = {"run", kOneMassConfig, "--out", (dir / "r.h5").string()};
      } else {
        args = kSmallSweep;
        for (const char* a : {"--runs", "2", "--jobs", "2", "--out"}) args.push_back(a);
        args.push_back((dir / "sweep2").string());
      }
      INFO(cmd);
      CHECK(spawn(args, log, file_size_limit(kLimit)) == 1);
    }
    CHECK(fs::file_size(log) == kLimit);
    CHECK_FALSE(fs::exists(dir / "r.h5"));
    CHECK_FALSE(has_temporary(dir));
    CHECK_FALSE(has_temporary(dir / "sweep2"));
  }
}

TEST_CASE("a full disk (a full tmpfs) is an error, not a crash", "[apps][faults]") {
  const auto dir = temp_dir("tmpfs");
  const auto disk = dir / "disk";
  fs::create_directories(disk);
  if (mount("tmpfs", disk.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, "size=256k,mode=0755") != 0) {
    const int err = errno;
    WARN("skipped: cannot mount a tmpfs to fill (" << std::strerror(err)
                                                    << "); needs root and mount(2) permission. The "
                                                       "file size limit test covers the same paths.");
    return;
  }
  struct Unmount {
    fs::path path;
    ~Unmount() { umount2(path.c_str(), MNT_DETACH); }
  } unmount{disk};

  // The disk estimate (issue 25) refuses what would not fit before any work; the failure of a
  // write that runs out of space anyway (another process filling the disk meanwhile) is the
  // RLIMIT_FSIZE test's path, which statvfs does not see.
  SECTION("scl run: refused before any work (exit 2), the estimate named, nothing on the disk") {
    const auto out = disk / "r.h5";
    const int code = spawn({"run", kOneMassConfig, "--out", out.string()}, dir / "log");
    const std::string log = read(dir / "log");
    INFO(log);
    CHECK(code == 2);
    CHECK(log.find(out.string() + ": the run needs an estimated") != std::string::npos);
    CHECK(log.find("of disk") != std::string::npos);
    CHECK(log.find("free on " + disk.string()) != std::string::npos);
    CHECK(entries(disk).empty());
  }

  SECTION("scl sweep that would fill the disk: refused before any work, no result file") {
    const auto out = disk / "sweep";
    auto args = kSmallSweep;
    for (const char* a : {"--runs", "10", "--jobs", "1", "--out"}) args.push_back(a);
    args.push_back(out.string());
    const int code = spawn(args, dir / "log");
    const std::string log = read(dir / "log");
    INFO(log);
    CHECK(code == 2);
    CHECK(log.find("the 10 runs needs an estimated") != std::string::npos);
    CHECK_FALSE(has_temporary(out));
    for (const auto& name : entries(out)) CHECK(name.find(".h5") == std::string::npos);
    CHECK_FALSE(fs::exists(out / "summary.csv"));
  }

  SECTION("a summary-level sweep fits where the full one does not") {
    const auto out = disk / "sweep-summary";
    std::vector<std::string> args = {"sweep", kOneMassConfig, "--set", "stages[0].duration=1",
                                     "--runs", "3", "--jobs", "1", "--out", out.string()};
    const int code = spawn(args, dir / "log");
    INFO(read(dir / "log"));
    CHECK(code == 0);
    CHECK(fs::exists(out / "summary.csv"));
  }

  SECTION("another process filling the disk mid-run: the streamed run's space was reserved") {
    // ~17 MB streamed (20 MiB estimated and reserved) on a 24 MiB tmpfs, which someone else
    // fills while the temporary grows: the run still ends complete.
    const auto big = dir / "big";
    fs::create_directories(big);
    REQUIRE(mount("tmpfs", big.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, "size=24m,mode=0755") == 0);
    struct Unmount2 {
      fs::path path;
      ~Unmount2() { umount2(path.c_str(), MNT_DETACH); }
    } unmount_big{big};
    const auto out = big / "r.h5";
    const pid_t pid = start_scl({"run", kOneMassConfig, "-q", "--set", "stages[0].duration=2000", "--out",
                                 out.string()},
                                dir / "log", "w");
    const auto tmp = big / ("r.h5.tmp." + std::to_string(pid));
    std::error_code ec;
    for (int i = 0; i < 5000 && !(fs::exists(tmp, ec) && fs::file_size(tmp, ec) > (1u << 20)); ++i)
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    const bool mid_run = fs::exists(tmp, ec);
    { std::ofstream(big / "fill") << std::string(24u << 20, '.'); }  // fills what is left
    const int code = wait_exit_code(pid);
    INFO(read(dir / "log") << (mid_run ? "" : " (the fill came after the run)"));
    CHECK(code == 0);
    CHECK(h5attr(out, "f.attrs['complete'] == 1 and f['stages/0/x'].shape[0] == 200000") == 0);
    CHECK_FALSE(has_temporary(big));
  }

  SECTION("stderr on the full disk too: still a non-zero exit") {
    std::ofstream(disk / "fill") << std::string(256 * 1024, '.');  // fills what is left
    auto args = kSmallSweep;
    for (const char* a : {"--runs", "2", "--jobs", "2", "--out"}) args.push_back(a);
    args.push_back((disk / "sweep").string());
    // Refused up front now (the disk estimate), with the message lost: still exit 2.
    CHECK(spawn(args, disk / "log") == 2);
    CHECK(spawn({"run", kOneMassConfig, "--out", (disk / "r.h5").string()}, disk / "log") == 2);
    CHECK_FALSE(fs::exists(disk / "r.h5"));
    CHECK_FALSE(has_temporary(disk));
  }
}

namespace {

/// summary.csv without its wall_seconds column (which differs from run to run).
std::string summary_without_wall(const fs::path& csv) {
  std::ifstream in(csv);
  std::string out, line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (cells.size() > 6) cells.erase(cells.begin() + 6);  // seed,stage,...,tracking_rmse,wall_seconds
    for (std::size_t i = 0; i < cells.size(); ++i) out += (i ? "," : "") + cells[i];
    out += "\n";
  }
  return out;
}

}  // namespace

TEST_CASE("kill -9 at random points of a packed sweep, then --resume: the summary equals an uninterrupted sweep's",
          "[apps][faults]") {
  const auto dir = temp_dir("kill9-pack");
  const auto reference = dir / "reference", killed = dir / "killed";
  const std::vector<std::string> base = {"sweep", kSource + "/configs/msd/one_mass.yaml", "-q", "--runs", "600",
                                         "--jobs", "2", "--pack"};
  auto ref_args = base;
  ref_args.insert(ref_args.end(), {"--out", reference.string()});
  REQUIRE(spawn(ref_args, dir / "reference-log") == 0);
  auto args = base;
  args.insert(args.end(), {"--out", killed.string(), "--resume"});
  // Kill points spread over the sweep (~1.5 s on 2 cores), drawn from a fixed seed: inside runs,
  // inside batch writes, inside --resume's checks of the packed runs.
  std::mt19937 rng(20261221);
  std::uniform_int_distribution<int> delay_ms(30, 1300);
  const auto pack = killed / "one_mass-pack.h5";
  int kills = 0;
  for (int k = 0; k < 8; ++k) {
    const int ms = delay_ms(rng);
    const int code = run_and_signal(args, SIGKILL, std::chrono::milliseconds(ms), dir / "killed-log");
    INFO("kill " << k << " after " << ms << " ms: exit " << code);
    if (code == 128 + SIGKILL) ++kills;
    // Whatever the point, the pack on disk is one a writer finished: readable and undamaged.
    if (fs::exists(pack)) CHECK(spawn({"unpack", pack.string(), "--verify"}, dir / "verify-log") == 0);
    // A killed sweep leaves no summary.csv for merge to take... unless a previous one finished.
  }
  CHECK(kills >= 4);  // most points fall inside the sweep
  REQUIRE(spawn(args, dir / "final-log") == 0);
  INFO(read(dir / "final-log"));
  CHECK(summary_without_wall(killed / "summary.csv") == summary_without_wall(reference / "summary.csv"));
  // The directory is the pack and summary.csv: every run packed, no file or temporary left.
  CHECK(entries(killed) == std::set<std::string>{"one_mass-pack.h5", "summary.csv"});
  CHECK(spawn({"unpack", pack.string(), "--verify"}, dir / "verify-log") == 0);
  CHECK(h5attr(pack, "f.attrs['runs'] == 600 and list(f['seed'][...]) == list(range(1, 601))") == 0);
  // merge takes it, verifying every packed run.
  CHECK(spawn({"merge", killed.string(), "--out", (dir / "merged").string()}, dir / "merge-log") == 0);
  CHECK(read(dir / "merge-log").find("600 result files verified (600 of them packed)") != std::string::npos);
}

TEST_CASE("a packed run damaged on disk is found by merge, unpack --verify and --resume", "[apps][faults]") {
  const auto dir = temp_dir("pack-damage");
  const auto sweep = dir / "sweep";
  const std::vector<std::string> args = {"sweep", kSource + "/configs/msd/one_mass.yaml", "-q", "--runs", "5",
                                         "--jobs", "1", "--pack", "--out", sweep.string()};
  REQUIRE(spawn(args, dir / "log") == 0);
  const auto pack = sweep / "one_mass-pack.h5";
  // Flip a byte near the end of the file: inside the last run's stored bytes (`images` is the
  // last dataset written, contiguous).
  {
    std::fstream f(pack, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(-200, std::ios::end);
    char c = 0;
    f.get(c);
    f.seekp(-200, std::ios::end);
    f.put(static_cast<char>(c ^ 0x5a));
  }
  CHECK(spawn({"unpack", pack.string(), "--verify"}, dir / "verify-log") != 0);
  CHECK(read(dir / "verify-log").find("sha256 mismatch") != std::string::npos);
  CHECK(spawn({"merge", sweep.string(), "--out", (dir / "merged").string()}, dir / "merge-log") != 0);
  CHECK(read(dir / "merge-log").find("sha256 mismatch") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "merged" / "summary.csv"));
  // --resume leaves the damaged run out and reruns it.
  auto resume = args;
  resume.erase(resume.begin() + 2);  // not -q: the log names what it does
  resume.push_back("--resume");
  CHECK(spawn(resume, dir / "resume-log") == 0);
  INFO(read(dir / "resume-log"));
  CHECK(read(dir / "resume-log").find("left out of the pack (rerun)") != std::string::npos);
  CHECK(read(dir / "resume-log").find("5 runs (4 resumed, 0 failed)") != std::string::npos);
  CHECK(spawn({"unpack", pack.string(), "--verify"}, dir / "verify-log") == 0);
  CHECK(spawn({"merge", sweep.string(), "--out", (dir / "merged").string()}, dir / "merge-log") == 0);
}
