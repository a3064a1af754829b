// Faults a long or hostile run meets: interruption, a vanished output directory, numerical
// trouble. Each must end in a reported error or a valid (possibly partial) file, never a crash.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <functional>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

namespace fs = std::filesystem;

namespace {

const std::string kSource = SCL_SOURCE_DIR;

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("scl-faults-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// Starts scl with `args` (stderr to `log`), sends `sig` after `delay`, returns the exit code.
int run_and_signal(const std::vector<std::string>& args, int sig, std::chrono::milliseconds delay,
                   const fs::path& log, const std::function<void()>& during = {}) {
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), "w", stderr);
    (void)f;
    std::vector<char*> argv;
    std::string bin = SCL_BINARY;
    argv.push_back(bin.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  std::this_thread::sleep_for(delay);
  if (during) during();
  if (sig != 0) kill(pid, sig);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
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

TEST_CASE("SIGINT and SIGTERM leave a valid file marked incomplete", "[apps][faults]") {
  for (int sig : {SIGINT, SIGTERM}) {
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
    int files = 0;
    for (const auto& e : fs::directory_iterator(dir)) files += e.path().extension() == ".h5";
    CHECK(files == 1);
  }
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
