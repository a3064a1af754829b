// Streamed records (issue 25): a run whose Recorder hands its series to io::ResultStream in blocks
// writes the file that the in-memory record and io::write_hdf5 write, bitwise on every dataset's
// values and shape (data_sha256, which the stream digests block by block, and scripts/h5compare
// on every value and attribute), at every record level, for stages of several blocks, and for a
// run interrupted mid-stage (whose digest the stream recomputes from the file).
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <unistd.h>

#include "common/error.hpp"
#include "config/loader.hpp"
#include "experiment/memory_estimate.hpp"
#include "experiment/run.hpp"
#include "experiment/stages.hpp"
#include "io/hdf5_writer.hpp"

using namespace scl;
using namespace scl::experiment;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("scl-stream-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// scripts/h5compare's exit code (0: every group, dataset and attribute equal but wall_seconds;
/// 77: no h5py).
int h5compare(const fs::path& a, const fs::path& b) {
  const std::string cmd = "/usr/bin/python3 -c 'import h5py' 2>/dev/null || exit 77; /usr/bin/python3 " +
                          std::string(SCL_SOURCE_DIR) + "/scripts/h5compare " + a.string() + " " +
                          b.string();
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// Runs `spec` in memory (write_hdf5) and streamed (ResultStream), both stopped after
/// `stop_after` steps of a stage when positive, and checks the files agree.
void check_streamed_equals_in_memory(const RunSpec& spec, const fs::path& dir, std::int64_t stop_after = 0) {
  const fs::path memory = dir / "memory.h5", streamed = dir / "streamed.h5";
  std::atomic<bool> stop{false};
  RunOptions opts;
  if (stop_after > 0) {
    opts.stop = &stop;
    opts.progress_every = 1;
    opts.progress = [&](int, std::int64_t done, std::int64_t) {
      if (done == stop_after) stop = true;
    };
  }
  const RunRecord in_memory = run(spec, "test", opts);
  io::write_hdf5(in_memory, memory.string());
  stop = false;
  RunRecord streamed_record;
  {
    io::ResultStream stream(streamed.string(), estimate_run_disk(spec));
    opts.sink = &stream;
    streamed_record = run(spec, "test", opts);
    CHECK_FALSE(fs::exists(streamed));  // written to the temporary until commit
    CHECK(fs::exists(stream.temporary()));
    stream.commit(streamed_record);
  }
  CHECK(streamed_record.complete == (stop_after <= 0));
  CHECK(streamed_record.complete == in_memory.complete);
  REQUIRE(streamed_record.stages.size() == in_memory.stages.size());
  for (const StageRecord& s : streamed_record.stages) {
    CHECK(s.streamed == (s.record.level != RecordLevel::kSummary));
    CHECK(s.t.size() == 0);
    CHECK(s.x.rows() == 0);
    CHECK(s.updates.empty());
  }
  const io::RunSummary a = io::read_summary(memory.string()), b = io::read_summary(streamed.string());
  CHECK(a.complete == b.complete);
  CHECK(a.data_sha256 == b.data_sha256);  // every dataset's path, shape and bytes
  CHECK(a.record_level == b.record_level);
  REQUIRE(a.stages.size() == b.stages.size());
  for (std::size_t i = 0; i < a.stages.size(); ++i) {
    CHECK(a.stages[i].fss_entries == b.stages[i].fss_entries);
    CHECK(a.stages[i].updates_accepted == b.stages[i].updates_accepted);
  }
  CHECK(io::verify_result(streamed.string()).empty());  // the streamed digest is the file's
  CHECK(io::verify_result(memory.string()).empty());
  const int compared = h5compare(memory, streamed);
  if (compared == 77) WARN("scripts/h5compare skipped: no h5py for /usr/bin/python3");
  else CHECK(compared == 0);
  for (const auto& e : fs::directory_iterator(dir))
    CHECK(e.path().filename().string().find(".tmp.") == std::string::npos);
}

RunSpec one_mass_run(double duration, RecordSpec record) {
  RunSpec spec;
  spec.name = "one_mass_stream";
  spec.seed = 7;
  StageSpec s = scl_test::one_mass_stage();
  s.duration = duration;
  s.sysid.enabled = true;
  s.sysid.record_every = 1;  // one identification row a step: several blocks of them
  s.record = record;
  spec.stages = {s, s};
  spec.stages[1].name = "again";
  spec.resolved_yaml = "seed: 7\n";
  return spec;
}

RecordSpec level(RecordLevel l, std::int64_t every = 1) {
  RecordSpec r;
  r.level = l;
  r.every = every;
  return r;
}

}  // namespace

TEST_CASE("a streamed run writes the in-memory record's file, over several blocks",
          "[experiment][stream]") {
  // 40 000 steps a stage: 3 blocks of per-step and identification rows, 3 of kernel updates
  // (5-sample epochs of 15 features: 533 updates).
  REQUIRE(stream_block_rows(40000, kStreamBlockRows) == 13334);
  for (const RecordSpec& r : {level(RecordLevel::kFull), level(RecordLevel::kDecimated, 3),
                              level(RecordLevel::kSummary)}) {
    INFO(to_string(r.level));
    const fs::path dir = temp_dir(std::string("blocks-") + to_string(r.level));
    check_streamed_equals_in_memory(one_mass_run(400, r), dir);
    if (r.level != RecordLevel::kFull) continue;
    // No safety filter: its integer series are their fill values throughout, and not one of their
    // chunks is written (the values above were read back equal all the same).
    const std::string cmd =
        "/usr/bin/python3 -c 'import h5py' 2>/dev/null || exit 77; /usr/bin/python3 -c \"import h5py, sys; "
        "f = h5py.File('" + (dir / "streamed.h5").string() + "', 'r'); g = f['stages/0/safety']; "
        "sys.exit(0 if all(g[n].id.get_storage_size() == 0 and g[n].shape == (40000,) for n in "
        "('mode', 'backup_steps_left', 'candidates_tried', 'backup_index', 'backup_source')) "
        "and (g['mode'][...] == -1).all() and f['stages/0/x'].id.get_storage_size() > 0 else 1)\"";
    const int status = std::system(cmd.c_str());
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    if (code == 77) WARN("storage check skipped: no h5py for /usr/bin/python3");
    else CHECK(code == 0);
  }
}

TEST_CASE("a streamed run interrupted mid-stage writes the in-memory record's file",
          "[experiment][stream]") {
  // Stopped after 25 000 steps of the first stage: a block and a half of rows, fewer updates
  // than expected (the digest is recomputed from the file), incomplete.
  check_streamed_equals_in_memory(one_mass_run(400, level(RecordLevel::kFull)), temp_dir("interrupted"), 25000);
  check_streamed_equals_in_memory(one_mass_run(400, level(RecordLevel::kDecimated, 7)),
                                  temp_dir("interrupted-decimated"), 25000);
}

TEST_CASE("a streamed run of shipped configs writes the in-memory record's file",
          "[experiment][stream]") {
  // SHERPA's safety series and SSS, the identifier's rows, a supervisor, the quadrotor's sizes.
  for (const char* name : {"msd/safe_curriculum", "quadrotor/flat", "aircraft/himat_pitch"}) {
    INFO(name);
    RunSpec spec = config::load_file(std::string(SCL_SOURCE_DIR) + "/configs/" + name + ".yaml", {});
    for (StageSpec& s : spec.stages) s.duration = std::min(s.duration, 10.0);
    check_streamed_equals_in_memory(spec, temp_dir(fs::path(name).filename().string()));
  }
}

TEST_CASE("a stream destroyed before commit leaves no file and no temporary", "[experiment][stream]") {
  const fs::path dir = temp_dir("abandoned");
  const fs::path out = dir / "r.h5";
  const RunSpec spec = one_mass_run(2, level(RecordLevel::kFull));
  std::string temporary;
  {
    io::ResultStream stream(out.string(), estimate_run_disk(spec));
    temporary = stream.temporary();
    RunOptions opts;
    opts.sink = &stream;
    (void)run(spec, "test", opts);
    CHECK(fs::exists(temporary));
  }  // an exception or an interrupted sweep run: no commit
  CHECK_FALSE(fs::exists(temporary));
  CHECK_FALSE(fs::exists(out));
  CHECK(fs::is_empty(dir));
}

TEST_CASE("the stream's reservation: more than the file size limit is refused up front",
          "[experiment][stream]") {
  const fs::path dir = temp_dir("reserve");
  const fs::path out = dir / "r.h5";
  // RLIMIT_FSIZE of this process, lowered for the check and restored.
  rlimit old{};
  REQUIRE(getrlimit(RLIMIT_FSIZE, &old) == 0);
  const rlimit low{rlim_t{1} << 20, old.rlim_max};
  REQUIRE(setrlimit(RLIMIT_FSIZE, &low) == 0);
  std::string error;
  try {
    io::ResultStream stream(out.string(), std::uint64_t{64} << 20);
  } catch (const RunError& e) {
    error = e.what();
  }
  REQUIRE(setrlimit(RLIMIT_FSIZE, &old) == 0);
  CHECK(error.find(out.string() + ": cannot write result: reserve") != std::string::npos);
  CHECK(error.find("File too large") != std::string::npos);
  CHECK(fs::is_empty(dir));
  // Within it: the reserved blocks beyond the end are released at commit.
  const RunSpec spec = one_mass_run(2, level(RecordLevel::kFull));
  {
    io::ResultStream stream(out.string(), std::uint64_t{256} << 20);
    RunOptions opts;
    opts.sink = &stream;
    stream.commit(run(spec, "test", opts));
  }
  struct stat st {};
  REQUIRE(::stat(out.c_str(), &st) == 0);
  CHECK(static_cast<std::uint64_t>(st.st_blocks) * 512 < (std::uint64_t{4} << 20));
  CHECK(io::verify_result(out.string()).empty());
}
