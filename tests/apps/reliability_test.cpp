// Issue 18: no crash, no silent wrong result, no lost run at the sizes users reach. End to end
// through the scl binary: --jobs, the memory estimate against the measured peak, provenance and
// integrity on --resume and merge, stale temporaries, merges above 4096 rows, output paths,
// config size and seeds.
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "scl_process.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kSource = SCL_SOURCE_DIR;
const std::string kOneMass = kSource + "/configs/msd/one_mass.yaml";

using scl_test::capture;
using scl_test::Result;
using scl_test::run;
using scl_test::shell;
using scl_test::start_scl;

fs::path temp_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("scl-reliability-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

/// Exit code and peak resident set size (bytes) of scl with `args`, stderr to `log`; `child`
/// runs in the child before exec (e.g. setrlimit).
struct Measured {
  int code;
  long long max_rss;
};
Measured measure(const std::vector<std::string>& args, const fs::path& log,
                 const std::function<void()>& child = {}) {
  const pid_t pid = start_scl(args, log, "w", child);
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status),
          static_cast<long long>(usage.ru_maxrss) * 1024};
}

/// The estimate `scl validate` prints ("# memory estimate: N bytes ...").
long long validate_estimate(const std::string& args) {
  const Result r = run("validate " + args);
  INFO(r.output);
  REQUIRE(r.code == 0);
  const std::string tag = "# memory estimate: ";
  const auto at = r.output.find(tag);
  REQUIRE(at != std::string::npos);
  return std::stoll(r.output.substr(at + tag.size()));
}

int count_of(const std::string& text, const std::string& what) {
  int n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

}  // namespace

TEST_CASE("sweep --jobs outside 1..256 is refused before any work", "[apps][reliability]") {
  const auto dir = temp_dir("jobs");
  for (const char* jobs : {"-3", "0", "257", "1000"}) {
    const auto res =
        run("sweep " + kOneMass + " --runs 2 --jobs " + jobs + " --out " + (dir / "out").string());
    INFO(jobs << ": " << res.output);
    CHECK(res.code == 2);
    CHECK(res.output.find("--jobs: expected a number from 1 to 256") != std::string::npos);
    CHECK_FALSE(fs::exists(dir / "out" / "summary.csv"));
  }
  // More jobs than runs is clamped to the runs.
  const auto res =
      run("sweep " + kOneMass + " --runs 2 --jobs 256 -q --out " + (dir / "ok").string());
  INFO(res.output);
  CHECK(res.code == 0);
  CHECK(fs::exists(dir / "ok" / "summary.csv"));
}

TEST_CASE("sweep whose threads cannot all start runs on with fewer, no std::terminate",
          "[apps][reliability]") {
  // RLIMIT_NPROC counts threads; root is exempt from it, so the child runs as nobody.
  if (geteuid() != 0) {
    WARN("skipped: needs root to run the child as an unprivileged user with a thread limit");
    return;
  }
  const auto dir = temp_dir("threads");
  fs::permissions(dir, fs::perms::all);
  const auto m = measure({"sweep", kOneMass, "--runs", "40", "--jobs", "40", "--set",
                          "stages[0].duration=1", "--out", (dir / "out").string()},
                         dir / "log", [] {
                           if (setgid(65534) != 0 || setuid(65534) != 0) _exit(126);
                           const rlimit limit{8, 8};
                           if (setrlimit(RLIMIT_NPROC, &limit) != 0) _exit(126);
                         });
  const std::string log = read_file(dir / "log");
  INFO(log);
  CHECK(m.code == 0);
  CHECK(log.find("could start only") != std::string::npos);
  CHECK(log.find("40 runs (0 resumed, 0 failed)") != std::string::npos);
  CHECK(fs::exists(dir / "out" / "summary.csv"));
}

// Under AddressSanitizer (the sanitizer suite builds scl with it too) the process reserves
// terabytes of shadow address space and keeps freed memory in quarantine: an address-space
// limit cannot be set and resident sizes say nothing about scl's own allocations.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif

TEST_CASE("sweep under an address-space limit runs fewer jobs at a time", "[apps][reliability]") {
  if (kAddressSanitizer) {
    WARN("skipped under AddressSanitizer: RLIMIT_AS cannot hold its shadow memory");
    return;
  }
  // 200 threads reserve 200 stacks and malloc arenas: under ulimit -v 768 MiB the sweep runs as
  // many as fit instead of failing runs (or, before, ending in std::terminate).
  const auto dir = temp_dir("address_space");
  const auto m = measure({"sweep", kOneMass, "--runs", "200", "--jobs", "200", "--set",
                          "stages[0].duration=1", "--out", (dir / "out").string()},
                         dir / "log", [] {
                           const rlimit limit{rlim_t{768} << 20, rlim_t{768} << 20};
                           if (setrlimit(RLIMIT_AS, &limit) != 0) _exit(126);
                         });
  const std::string log = read_file(dir / "log");
  INFO(log);
  CHECK(m.code == 0);
  CHECK(log.find("at a time") != std::string::npos);
  CHECK(log.find("200 runs (0 resumed, 0 failed)") != std::string::npos);
  CHECK(fs::exists(dir / "out" / "summary.csv"));
}

TEST_CASE("the memory estimate bounds the measured peak over a range of sizes",
          "[apps][reliability]") {
  if (kAddressSanitizer) {
    WARN("skipped under AddressSanitizer: its shadow memory and quarantine are in the peak");
    return;
  }
  // Each run in its own process; ru_maxrss of the child is its peak resident set.
  const auto dir = temp_dir("memory");
  struct Case {
    std::string config, sets;
  };
  const std::string quad = kSource + "/configs/quadrotor/flat.yaml";
  const std::string safe = kSource + "/configs/msd/safe_curriculum.yaml";
  const std::vector<Case> cases = {
      {kOneMass, "--set stages[0].duration=1"},
      {kOneMass, "--set stages[0].duration=100"},
      {kOneMass, "--set stages[0].duration=2000"},
      {kOneMass, "--set stages[0].duration=20000"},  // 2e6 steps
      {kOneMass,
       "--set stages[0].duration=200 --set stages[0].sysid.enabled=true --set "
       "stages[0].sysid.record_every=1"},
      {kOneMass,
       "--set stages[0].duration=100 --set stages[0].agent.sample_factor=2000"},  // big epochs
      {quad, "--set stages[0].duration=300"},
      {safe, "--set defaults.duration=20"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    const long long estimate = validate_estimate(c.config + " " + c.sets);
    const fs::path out = dir / ("r" + std::to_string(i) + ".h5");
    // A large file already at the output path is replaced, never read: libhdf5's core driver
    // used to load it whole (a sparse file: no disk space needed).
    write_file(out, "old");
    fs::resize_file(out, std::uintmax_t{512} << 20);
    std::vector<std::string> args = {"run", c.config, "-q", "--out", out.string()};
    std::stringstream sets(c.sets);
    for (std::string word; sets >> word;) args.push_back(word);
    const auto m = measure(args, dir / "log");
    INFO(c.config << " " << c.sets << ": estimate " << estimate << " B, peak RSS " << m.max_rss
                  << " B; " << read_file(dir / "log"));
    CHECK(m.code == 0);
    CHECK(m.max_rss <= estimate);
  }
}

TEST_CASE("a run over the memory limit is refused before any work, with the figures",
          "[apps][reliability]") {
  const auto dir = temp_dir("refuse");
  const auto out = dir / "r.h5";
  // Streamed runs (issue 25) need memory for one block of the series, whatever their length:
  // what is refused is a large working set, here epochs of 1.5e7 samples (the learner's regressor
  // and its QR, ~3.8 GiB).
  const std::string big_epochs = " --set stages[0].agent.sample_factor=1000000";
  const auto start = std::chrono::steady_clock::now();
  const auto big = run("run " + kOneMass + big_epochs + " --out " + out.string());
  const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
  INFO(big.output);
  CHECK(big.code == 2);
  CHECK(big.output.find("the run needs an estimated") != std::string::npos);
  CHECK(big.output.find("largest: stages[0]") != std::string::npos);
  CHECK(big.output.find("more than the memory limit of 2.00 GiB") != std::string::npos);
  CHECK(took.count() < 5.0);
  CHECK_FALSE(fs::exists(out));
  const auto v = run("validate " + kOneMass + big_epochs);
  CHECK(v.output.find("over the limit, scl run and sweep refuse it") != std::string::npos);
  // A 1e8-step full-level stage (~10 GB of series) is within the memory limit, streamed; its
  // disk estimate says what the file needs.
  CHECK(validate_estimate(kOneMass + " --set stages[0].duration=1000000") < (256LL << 20));
  const auto long_run = run("validate " + kOneMass + " --set stages[0].duration=1000000");
  const auto disk_at = long_run.output.find("# disk estimate: ");
  REQUIRE(disk_at != std::string::npos);
  CHECK(std::stoll(long_run.output.substr(disk_at + 17)) > (9LL << 30));  // ~100 B a step
  // The message names the stage that costs most.
  const auto second = run("run " + kSource + "/configs/msd/curriculum.yaml --set stages[1].agent.sample_factor=1000000 --out " +
                          out.string());
  CHECK(second.code == 2);
  CHECK(second.output.find("largest: stages[1]") != std::string::npos);
  // An explicit limit, and a malformed one.
  const auto small = run("run " + kOneMass + " --max-memory 10M --out " + out.string());
  CHECK(small.code == 2);
  CHECK(small.output.find("10.0 MiB") != std::string::npos);
  CHECK(run("run " + kOneMass + " --max-memory lots --out " + out.string()).code == 2);
  CHECK(
      run("sweep " + kOneMass + " --runs 2 --max-memory 10M --out " + (dir / "s").string()).code ==
      2);
  CHECK_FALSE(fs::exists(out));
  CHECK_FALSE(fs::exists(dir / "s" / "summary.csv"));
  // ulimit -v caps the limit too (not under AddressSanitizer, see above): epochs of 6e6 samples
  // (an estimated 1.58 GiB) under 1 GiB.
  if (kAddressSanitizer) return;
  const auto m = measure({"run", kOneMass, "--set", "stages[0].agent.sample_factor=400000", "--max-memory",
                          "100G", "--out", out.string()},
                         dir / "log", [] {
                           const rlimit limit{rlim_t{1} << 30, rlim_t{1} << 30};
                           if (setrlimit(RLIMIT_AS, &limit) != 0) _exit(126);
                         });
  INFO(read_file(dir / "log"));
  CHECK(m.code == 2);
  CHECK(read_file(dir / "log").find("memory limit of 1.00 GiB") != std::string::npos);
}

TEST_CASE("sweep --resume reruns exactly the runs whose provenance or data differ",
          "[apps][reliability]") {
  const auto dir = temp_dir("resume");
  const std::string out = (dir / "out").string();
  // Full level: the byte flipped below is in a per-step dataset (/stages/0/x).
  const std::string base =
      "sweep " + kOneMass + " --runs 3 --set stages[0].duration=5 --record full --out " + out;
  REQUIRE(run(base + " -q").code == 0);
  const std::string first = read_file(dir / "out" / "summary.csv");

  // Same config: all three reused.
  auto same = run(base + " --resume");
  INFO(same.output);
  CHECK(same.code == 0);
  CHECK(same.output.find("3 runs (3 resumed, 0 failed)") != std::string::npos);

  // Another --set: every run was made by another config and is rerun.
  auto other =
      run("sweep " + kOneMass + " --runs 3 --set stages[0].duration=6 --record full --resume --out " + out);
  INFO(other.output);
  CHECK(other.code == 0);
  CHECK(other.output.find("3 runs (0 resumed, 0 failed)") != std::string::npos);
  CHECK(count_of(other.output, "config_sha256 differs") == 3);
  CHECK(read_file(dir / "out" / "summary.csv") != first);

  // Back to the first config, then flip one byte inside seed 2's /stages/0/x data.
  REQUIRE(run(base + " --resume -q").code == 0);
  const fs::path victim = dir / "out" / "one_mass-seed2.h5";
  REQUIRE(shell("/usr/bin/python3 -c \"import h5py; f=h5py.File('" + victim.string() +
                "','r'); d=f['stages/0/x']; print(d.id.get_offset() if d.chunks is None else "
                "d.id.get_chunk_info(0).byte_offset)\" > " +  // streamed: chunked, uncompressed
                (dir / "offset").string()) == 0);
  const long offset = std::stol(read_file(dir / "offset")) + 17;
  {
    std::fstream f(victim, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(offset);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x10);
    f.seekp(offset);
    f.write(&c, 1);
  }
  // merge detects it, names the file and writes nothing.
  const auto merged = run("merge " + out + " --out " + (dir / "merged").string());
  INFO(merged.output);
  CHECK(merged.code == 2);
  CHECK(merged.output.find("one_mass-seed2.h5: data_sha256 mismatch") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "merged" / "summary.csv"));
  // resume reruns that one run only.
  const auto damaged = run(base + " --resume");
  INFO(damaged.output);
  CHECK(damaged.code == 0);
  CHECK(damaged.output.find("3 runs (2 resumed, 0 failed)") != std::string::npos);
  CHECK(damaged.output.find("one_mass-seed2.h5: rerun: data_sha256 mismatch") != std::string::npos);
  CHECK(run("merge " + out + " --out " + (dir / "merged").string()).code == 0);
}

TEST_CASE("a full-level sweep streams two files at a time that equal scl run's", "[apps][reliability]") {
  // Two worker threads stream to two files through one libhdf5 (lib/io's lock per block).
  const auto dir = temp_dir("parallel_streams");
  const std::string sets = " --set stages[0].duration=200 --set stages[0].sysid.enabled=true";
  REQUIRE(run("sweep " + kOneMass + sets + " --record full --runs 4 --jobs 2 -q --out " + (dir / "s").string())
              .code == 0);
  for (int seed = 1; seed <= 4; ++seed) {
    const fs::path single = dir / ("r" + std::to_string(seed) + ".h5");
    REQUIRE(run("run " + kOneMass + sets + " -q --seed " + std::to_string(seed) + " --out " + single.string())
                .code == 0);
    const fs::path swept = dir / "s" / ("one_mass-seed" + std::to_string(seed) + ".h5");
    INFO(swept.string());
    CHECK(shell("/usr/bin/python3 " + kSource + "/scripts/h5compare " + single.string() + " " + swept.string()) == 0);
  }
}

TEST_CASE("sweep --resume removes temporaries of dead writers only", "[apps][reliability]") {
  const auto dir = temp_dir("stale");
  const fs::path out = dir / "out";
  fs::create_directories(out);
  const fs::path dead = out / "one_mass-seed1.h5.tmp.999999999";  // above any pid_max
  const fs::path live = out / ("one_mass-seed2.h5.tmp." + std::to_string(getpid()));
  const fs::path other = out / "notes.txt.tmp.999999999";  // not ours
  write_file(dead, "partial");
  write_file(live, "partial");
  write_file(other, "keep");
  const auto res = run("sweep " + kOneMass +
                       " --runs 2 --set stages[0].duration=2 --resume --out " + out.string());
  INFO(res.output);
  CHECK(res.code == 0);
  CHECK_FALSE(fs::exists(dead));
  CHECK(fs::exists(live));
  CHECK(fs::exists(other));
  CHECK(res.output.find("removed 1 temporary file") != std::string::npos);
}

TEST_CASE("merge of 4 shards totalling 30000 rows equals the unsharded summary",
          "[apps][reliability]") {
  // Synthetic summaries (10 000 runs x 3 stages): merge must work above 4096 rows, where
  // summary.h5 used to fail after summary.csv had been written.
  const auto dir = temp_dir("merge");
  const std::string header =
      "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,"
      "fss_unfiltered,fss_certified,diverged,sim_time,updates_accepted,rejected_rank_deficient,"
      "rejected_ill_conditioned,rejected_non_finite,rejected_singular_H_uu,"
      "rejected_indefinite_H_uu,filter_approve,filter_suggest,filter_backup,filter_last_resort,"
      "cost_suboptimality,config\n";
  std::string all = header;
  std::vector<std::string> shards(4, header);
  for (int seed = 1; seed <= 10000; ++seed)
    for (int stage = 0; stage < 3; ++stage) {
      char line[512];
      std::snprintf(line, sizeof line,
                    "%d,%d,%d,%.10g,%d,%.10g,%.6f,%d,%d,%d,%d,%.10g,%d,%d,%d,%d,%d,%d,%d,%d,%d,%d,"
                    "%.10g,curriculum\n",
                    seed, stage, (seed + stage) % 3 != 0, 1.0 / seed, seed % 7,
                    0.001 * stage + 1e-6 * seed, 0.5, seed % 11, seed % 5, seed % 2,
                    seed % 13 == 0, 50.0 - (seed % 13 == 0 ? 0.01 * (seed % 100) : 0.0),
                    seed % 17, seed % 3, seed % 4, seed % 6, seed % 8, seed % 9, 4000 + seed,
                    seed % 19, seed % 23, seed % 29 + stage, 1e-3 * seed + stage);
      all += line;
      shards[static_cast<std::size_t>((seed - 1) / 2500)] += line;
    }
  fs::create_directories(dir / "whole");
  write_file(dir / "whole" / "summary.csv", all);
  std::string inputs;
  for (int i = 0; i < 4; ++i) {
    const fs::path shard = dir / ("shard-" + std::to_string(i));
    fs::create_directories(shard);
    write_file(shard / "summary.csv", shards[static_cast<std::size_t>(i)]);
    inputs += " " + shard.string();
  }
  const auto a = run("merge" + inputs + " --out " + (dir / "a").string());
  INFO(a.output);
  REQUIRE(a.code == 0);
  CHECK(a.output.find("30000 rows read, 30000 unique") != std::string::npos);
  const auto b = run("merge " + (dir / "whole").string() + " --out " + (dir / "b").string());
  REQUIRE(b.code == 0);
  CHECK(read_file(dir / "a" / "summary.csv") == read_file(dir / "b" / "summary.csv"));
  CHECK(read_file(dir / "a" / "summary.csv") == all);  // already in (config, seed, stage) order
  CHECK(shell("h5diff -q " + (dir / "a" / "summary.h5").string() + " " +
              (dir / "b" / "summary.h5").string()) == 0);
  CHECK(shell("/usr/bin/python3 -c \"import h5py,sys; f=h5py.File('" +
              (dir / "a" / "summary.h5").string() +
              "','r'); sys.exit(0 if f['seed'].shape == (30000,) and f['config'][29999] == "
              "b'curriculum' and f['filter_last_resort'][29999] == 10000 % 29 + 2 and "
              "f['rejected_indefinite_H_uu'][0] == 1 else 1)\"") == 0);
  // A shard of an earlier version (13 columns) merges with the others; its new columns are 0
  // (cost_suboptimality NaN).
  const fs::path old_shard = dir / "old";
  fs::create_directories(old_shard);
  write_file(old_shard / "summary.csv",
             "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,"
             "interventions,fss_unfiltered,fss_certified,diverged,sim_time,config\n"
             "20001,0,1,0.5,0,0.1,0.2,4,1,1,0,50,curriculum\n");
  const auto c = run("merge " + old_shard.string() + " " + (dir / "shard-0").string() + " --out " +
                     (dir / "c").string());
  INFO(c.output);
  REQUIRE(c.code == 0);
  const std::string merged = read_file(dir / "c" / "summary.csv");
  CHECK(merged.find("\n20001,0,1,0.5,0,0.1,0.200000,4,1,1,0,50,0,0,0,0,0,0,0,0,0,0,nan,curriculum\n") !=
        std::string::npos);
}

TEST_CASE("output paths that are not a result file are refused before the run",
          "[apps][reliability]") {
  const auto dir = temp_dir("paths");
  // An existing directory.
  fs::create_directories(dir / "adir");
  auto res = run("run " + kOneMass + " --out " + (dir / "adir").string());
  INFO(res.output);
  CHECK(res.code == 2);
  CHECK(res.output.find("an existing directory") != std::string::npos);
  CHECK(res.output.find("stage 0") == std::string::npos);  // before the run
  CHECK(fs::is_directory(dir / "adir"));
  // A symbolic link: neither it nor its target is replaced.
  write_file(dir / "target", "precious");
  fs::create_symlink(dir / "target", dir / "link.h5");
  res = run("run " + kOneMass + " --out " + (dir / "link.h5").string());
  CHECK(res.code == 2);
  CHECK(res.output.find("a symbolic link") != std::string::npos);
  CHECK(fs::is_symlink(dir / "link.h5"));
  CHECK(read_file(dir / "target") == "precious");
  // A device node.
  res = run("run " + kOneMass + " --out /dev/null");
  CHECK(res.code == 2);
  CHECK(res.output.find("not a regular file") != std::string::npos);
  struct stat st {};
  REQUIRE(stat("/dev/null", &st) == 0);
  CHECK(S_ISCHR(st.st_mode));
  // The config itself.
  fs::copy_file(kOneMass, dir / "cfg.yaml");
  const std::string before = read_file(dir / "cfg.yaml");
  res = run("run " + (dir / "cfg.yaml").string() + " --out " + (dir / "cfg.yaml").string());
  CHECK(res.code == 2);
  CHECK(res.output.find("the config file") != std::string::npos);
  CHECK(read_file(dir / "cfg.yaml") == before);
  // A sweep whose result file name is taken by a directory: refused up front, nothing written.
  fs::create_directories(dir / "sweep" / "one_mass-seed2.h5");
  res = run("sweep " + kOneMass + " --runs 3 --out " + (dir / "sweep").string());
  INFO(res.output);
  CHECK(res.code == 2);
  CHECK(res.output.find("one_mass-seed2.h5: output path is an existing directory") !=
        std::string::npos);
  CHECK_FALSE(fs::exists(dir / "sweep" / "summary.csv"));
  CHECK_FALSE(fs::exists(dir / "sweep" / "one_mass-seed1.h5"));
  // merge --out where summary.csv is a directory.
  fs::create_directories(dir / "m" / "summary.csv");
  fs::create_directories(dir / "in");
  write_file(
      dir / "in" / "summary.csv",
      "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,"
      "fss_unfiltered,fss_certified,config\n1,0,1,0.1,0,0.1,0.5,0,0,0,c\n");
  res = run("merge " + (dir / "in").string() + " --out " + (dir / "m").string());
  CHECK(res.code == 2);
  CHECK(res.output.find("summary.csv: output path is an existing directory") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "m" / "summary.h5"));
}

TEST_CASE("config size and seeds are bounded", "[apps][reliability]") {
  const auto dir = temp_dir("size");
  const auto start = std::chrono::steady_clock::now();
  const auto zero = run("validate /dev/zero");
  const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
  INFO(zero.output);
  CHECK(zero.code == 2);
  CHECK(zero.output.find("/dev/zero: config file larger than the limit of 1 MiB") !=
        std::string::npos);
  CHECK(took.count() < 5.0);
  // A valid config padded with comments past 1 MiB.
  write_file(dir / "big.yaml", read_file(kOneMass) + std::string(1 << 20, '#'));
  const auto big = run("validate " + (dir / "big.yaml").string());
  CHECK(big.code == 2);
  CHECK(big.output.find("larger than the limit") != std::string::npos);
  // Seeds above 2^63 - 1 cannot be stored in the resolved config: refused.
  const auto seed =
      run("run " + kOneMass + " --seed 9223372036854775808 --out " + (dir / "r.h5").string());
  CHECK(seed.code == 2);
  CHECK(seed.output.find("--seed: expected an integer in [0, 9223372036854775807]") !=
        std::string::npos);
  CHECK(run("sweep " + kOneMass + " --runs 2 --first-seed 9223372036854775807 --out " +
            (dir / "s").string())
            .code == 2);
  CHECK_FALSE(fs::exists(dir / "r.h5"));
  // The largest seed runs and its stored config validates again.
  REQUIRE(run("run " + kOneMass +
              " -q --set stages[0].duration=1 --seed 9223372036854775807 --out " +
              (dir / "max.h5").string())
              .code == 0);
  REQUIRE(shell("/usr/bin/python3 -c \"import h5py; f=h5py.File('" + (dir / "max.h5").string() +
                "','r'); open('" + (dir / "stored.yaml").string() +
                "','w').write(f.attrs['config'])\"") == 0);
  const auto again = run("validate " + (dir / "stored.yaml").string());
  INFO(again.output);
  CHECK(again.code == 0);
  CHECK(again.output.find("seed: 9223372036854775807") != std::string::npos);
}

TEST_CASE("stats and merge reject summary.csv cells with trailing garbage or negative counts",
          "[apps][reliability]") {
  const auto dir = temp_dir("csv");
  const std::string header =
      "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,"
      "fss_unfiltered,fss_certified,diverged,sim_time,config\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"1x,0,1,0.01,0,0.1,0.5,0,0,0,c", "column 1 (seed)"},
      {"1,0,1,0.01abc,0,0.1,0.5,0,0,0,c", "column 4 (gain_error)"},
      {"1,0,1,0.01,-3,0.1,0.5,0,0,0,c", "column 5 (fss_entries): expected an integer >= 0"},
      {"1,0,2,0.01,0,0.1,0.5,0,0,0,c", "column 3 (stabilising): expected 0 or 1"},
      {"1,0,1,0.01,0,0.1,0.5,-1,0,0,c", "column 8 (interventions)"},
  };
  for (const auto& [line, expect] : cases) {
    write_file(dir / "summary.csv", header + line + "\n");
    for (const std::string cmd : {"stats ", "merge "}) {
      const auto res = run(cmd + (dir / "summary.csv").string() +
                           (cmd == "merge " ? " --out " + (dir / "m").string() : ""));
      INFO(cmd << line << ": " << res.output);
      CHECK(res.code == 2);
      CHECK(res.output.find("summary.csv:2: " + expect) != std::string::npos);
    }
  }
  CHECK_FALSE(fs::exists(dir / "m" / "summary.csv"));
}
