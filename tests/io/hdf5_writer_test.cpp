#include "io/hdf5_writer.hpp"

#include <hdf5.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "common/error.hpp"
#include "io/hdf5_handle.hpp"

namespace scl::io {
namespace {

namespace fs = std::filesystem;
using detail::Handle;
using experiment::KernelUpdate;
using experiment::RowMatrix;
using experiment::RunRecord;
using experiment::StageRecord;

/// A fresh directory under /tmp, removed with everything in it at scope exit.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& tag)
      : path(fs::temp_directory_path() /
             ("scl_io_test_" + tag + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

/// Names of the entries in `dir` that contain ".tmp.".
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.find(".tmp.") != std::string::npos) found.push_back(name);
  }
  return found;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Stage 0: n = 2, p = 1, m = m_a = 2, d = n + p + m_a = 5, 4 steps in buffers of 6 rows, two
// kernel updates, no supervisor, no safety modes recorded.
// Stage 1: n = 2, p = 0 (r left unallocated), m = m_a = 1, 3 steps, no updates, failed DARE,
// a 1-row supervisor, safety modes recorded.
// The per-step series of a 2-state, 1-reference, 2-input stage, sized to `rows`.
void resize_series(StageRecord& a, Eigen::Index rows) {
  a.t.resize(rows);
  a.episode.resize(rows);
  a.cost.resize(rows);
  a.x.resize(rows, 2);
  a.x_meas.resize(rows, 2);
  a.r.resize(rows, 1);
  a.u.resize(rows, 2);
  a.u_agent.resize(rows, 2);
}

RunRecord make_record() {
  RunRecord run;
  run.scl_version = "0.1.0";
  run.seed = 18446744073709551557ULL;  // needs all 64 bits
  run.config_name = "msd_test";
  run.config_yaml = "seed: 42\nstages:\n  - name: a\n";
  run.complete = true;

  StageRecord a;
  a.name = "a";
  a.dt = 0.01;
  a.state_names = {"x1", "v1"};
  a.input_names = {"F1", "F2"};
  a.reference_names = {"r1"};
  a.agent_input_names = {"F1", "F2"};
  a.kernel_names = {"x1", "v1", "r1", "F1", "F2"};
  a.tracking_names = {"x1-r1"};
  a.steps = 4;
  const int rows = 6;  // preallocated beyond `steps`; rows 4 and 5 must not be written
  resize_series(a, rows);
  for (int k = 0; k < rows; ++k) {
    a.t(k) = 0.01 * k;
    a.episode(k) = k / 2;
    a.cost(k) = 100.0 + k;
    for (int j = 0; j < 2; ++j) {
      a.x(k, j) = 10.0 * k + j;
      a.x_meas(k, j) = 10.0 * k + j + 0.5;
      a.u(k, j) = -(10.0 * k + j);
      a.u_agent(k, j) = -(10.0 * k + j) - 0.5;
    }
    a.r(k, 0) = 1000.0 + k;
  }
  for (int k = 0; k < 2; ++k) {
    KernelUpdate up;
    up.t = 0.02 * (k + 1);
    up.status = k;
    up.condition = 1e3 * (k + 1);
    up.gain_error = 0.5 / (k + 1);
    up.closed_loop_radius = 0.9 + 0.01 * k;
    up.H.resize(5, 5);
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 5; ++j) up.H(i, j) = 100.0 * k + 10.0 * i + j;  // not symmetric
    up.K.resize(2, 3);
    up.K << 1, 2, 3, 4, 5, 6;
    up.K.array() += 10.0 * k;
    a.updates.push_back(up);
  }
  a.initial_H = Eigen::MatrixXd::Identity(5, 5);
  a.initial_H(0, 4) = 7.0;
  a.final_H = 3.0 * Eigen::MatrixXd::Identity(5, 5);
  a.final_K.resize(2, 3);
  a.final_K << 9, 8, 7, 6, 5, 4;
  a.optimum_K.resize(2, 3);
  a.optimum_K << 0.1, 0.2, 0.3, 0.4, 0.5, 0.6;
  a.optimum_H = 2.0 * Eigen::MatrixXd::Identity(5, 5);
  a.seed = 7;
  a.metrics.stabilising = true;
  a.metrics.gain_error = 0.125;
  a.metrics.fss_entries = 3;
  a.metrics.interventions = 5000000000LL;  // needs 64 bits
  a.metrics.tracking_rmse = 0.25;
  a.metrics.tracking_rmse_per_signal = Eigen::VectorXd::Constant(1, 0.25);
  a.metrics.wall_seconds = 1.5;
  a.metrics.closed_loop_radius = 0.91;
  a.metrics.updates_accepted = 1;
  a.metrics.updates_rejected = 1;
  a.metrics.rejected_ill_conditioned = 1;
  a.metrics.filter_approve = 2;
  a.metrics.filter_suggest = 1;
  a.metrics.filter_last_resort = 6000000000LL;  // needs 64 bits
  a.metrics.optimum_ok = true;

  StageRecord b;
  b.name = "b (ρ)";
  b.dt = 0.02;
  b.state_names = {"x1", "v1"};
  b.input_names = {"F1"};
  b.agent_input_names = {"F1"};
  b.kernel_names = {"x1", "v1", "F1"};
  b.supervisor_input_names = {"F0"};
  b.steps = 3;
  b.t = Eigen::VectorXd::LinSpaced(3, 0.0, 0.04);
  b.episode = Eigen::VectorXi::Zero(3);
  b.cost = Eigen::VectorXd::Ones(3);
  b.x = RowMatrix::Constant(3, 2, 1.0);
  b.x_meas = RowMatrix::Constant(3, 2, 2.0);
  b.u = RowMatrix::Constant(3, 1, 3.0);
  b.u_agent = RowMatrix::Constant(3, 1, 4.0);
  b.safety_mode = {-1, 0, 2};
  b.supervisor_K.resize(1, 2);
  b.supervisor_K << 8.0, 9.0;
  b.initial_H = Eigen::MatrixXd::Identity(3, 3);
  b.seed = 8;
  b.metrics.diverged = true;
  b.metrics.note = "DARE failed";
  b.metrics.wall_seconds = 0.75;

  run.stages = {a, b};
  return run;
}

// --- Reading back with the HDF5 C API ---------------------------------------------------------

Handle open_file(const std::string& path) {
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  REQUIRE(file.get() >= 0);
  return file;
}

template <class T>
struct Array {
  std::vector<hsize_t> dims;
  std::vector<T> data;
};

/// Reads dataset `name`, checking that it is stored as `file_type`.
template <class T>
Array<T> read_dataset(hid_t file, const std::string& name, hid_t file_type, hid_t mem_type) {
  INFO(name);
  Handle set(H5Dopen2(file, name.c_str(), H5P_DEFAULT), H5Dclose);
  REQUIRE(set.get() >= 0);
  Handle type(H5Dget_type(set.get()), H5Tclose);
  CHECK(H5Tequal(type.get(), file_type) > 0);
  Handle space(H5Dget_space(set.get()), H5Sclose);
  Array<T> out;
  out.dims.resize(H5Sget_simple_extent_ndims(space.get()));
  H5Sget_simple_extent_dims(space.get(), out.dims.data(), nullptr);
  out.data.resize(H5Sget_simple_extent_npoints(space.get()));
  if (!out.data.empty()) {
    REQUIRE(H5Dread(set.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data.data()) >= 0);
  }
  return out;
}

Array<double> read_doubles(hid_t file, const std::string& name) {
  return read_dataset<double>(file, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
}

using Dims = std::vector<hsize_t>;

/// Scalar attribute `name` of object `obj`, checking that it is stored as `file_type`.
template <class T>
T read_attr(hid_t file, const std::string& obj, const char* name, hid_t file_type, hid_t mem_type) {
  INFO(obj << " @" << name);
  Handle attr(H5Aopen_by_name(file, obj.c_str(), name, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  REQUIRE(attr.get() >= 0);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  CHECK(H5Tequal(type.get(), file_type) > 0);
  T value{};
  REQUIRE(H5Aread(attr.get(), mem_type, &value) >= 0);
  return value;
}

std::vector<std::string> read_strings(hid_t file, const std::string& obj, const char* name) {
  INFO(obj << " @" << name);
  Handle attr(H5Aopen_by_name(file, obj.c_str(), name, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  REQUIRE(attr.get() >= 0);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  REQUIRE(H5Tget_class(type.get()) == H5T_STRING);
  REQUIRE(H5Tis_variable_str(type.get()) > 0);
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  std::vector<char*> texts(H5Sget_simple_extent_npoints(space.get()), nullptr);
  std::vector<std::string> out;
  if (texts.empty()) return out;
  REQUIRE(H5Aread(attr.get(), type.get(), texts.data()) >= 0);
  for (char* text : texts) out.emplace_back(text);
  H5Dvlen_reclaim(type.get(), space.get(), H5P_DEFAULT, texts.data());
  return out;
}

std::string read_string(hid_t file, const std::string& obj, const char* name) {
  const std::vector<std::string> texts = read_strings(file, obj, name);
  REQUIRE(texts.size() == 1);
  return texts.front();
}

int read_int(hid_t file, const std::string& obj, const char* name) {
  return read_attr<int>(file, obj, name, H5T_STD_I32LE, H5T_NATIVE_INT);
}
std::int64_t read_int64(hid_t file, const std::string& obj, const char* name) {
  return read_attr<std::int64_t>(file, obj, name, H5T_STD_I64LE, H5T_NATIVE_INT64);
}
double read_double(hid_t file, const std::string& obj, const char* name) {
  return read_attr<double>(file, obj, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
}

// ---------------------------------------------------------------------------------------------

TEST_CASE("write_hdf5 writes the SPEC section 9 layout", "[io]") {
  const TempDir dir("layout");
  const std::string path = dir.file("run.h5");
  const RunRecord run = make_record();
  write_hdf5(run, path);
  REQUIRE(fs::exists(path));
  CHECK(temporaries(dir.path).empty());
  const Handle file = open_file(path);
  const hid_t f = file.get();

  SECTION("root attributes") {
    CHECK(read_string(f, "/", "scl_version") == "0.1.0");
    CHECK(read_attr<std::uint64_t>(f, "/", "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64) == run.seed);
    CHECK(read_string(f, "/", "config") == run.config_yaml);
    CHECK(read_string(f, "/", "config_name") == "msd_test");
    CHECK(read_int(f, "/", "complete") == 1);
    CHECK(read_int(f, "/", "stage_count") == 2);
  }

  SECTION("stage attributes") {
    const std::string s = "/stages/0";
    CHECK(read_string(f, s, "name") == "a");
    CHECK(read_strings(f, s, "state_names") == run.stages[0].state_names);
    CHECK(read_strings(f, s, "input_names") == run.stages[0].input_names);
    CHECK(read_strings(f, s, "reference_names") == run.stages[0].reference_names);
    CHECK(read_strings(f, s, "agent_input_names") == run.stages[0].agent_input_names);
    CHECK(read_strings(f, s, "kernel_names") == run.stages[0].kernel_names);
    CHECK(read_strings(f, s, "tracking_names") == run.stages[0].tracking_names);
    CHECK(read_strings(f, s, "supervisor_input_names").empty());
    CHECK(read_double(f, s, "dt") == 0.01);
    CHECK(read_attr<std::uint64_t>(f, s, "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64) == 7);
    CHECK(read_int64(f, s, "steps") == 4);
    CHECK(read_int(f, s, "stabilising") == 1);
    CHECK(read_double(f, s, "gain_error") == 0.125);
    CHECK(read_int64(f, s, "fss_entries") == 3);
    CHECK(read_int64(f, s, "interventions") == 5000000000LL);
    CHECK(read_double(f, s, "tracking_rmse") == 0.25);
    CHECK(read_double(f, s, "wall_seconds") == 1.5);
    CHECK(read_double(f, s, "closed_loop_radius") == 0.91);
    CHECK(read_int64(f, s, "updates_accepted") == 1);
    CHECK(read_int64(f, s, "updates_rejected") == 1);
    CHECK(read_int(f, s, "optimum_ok") == 1);
    CHECK(read_int(f, s, "diverged") == 0);
    CHECK(read_string(f, s, "note").empty());

    const std::string s1 = "/stages/1";
    CHECK(read_string(f, s1, "name") == "b (ρ)");
    CHECK(read_strings(f, s1, "reference_names").empty());
    CHECK(read_strings(f, s1, "tracking_names").empty());
    CHECK(read_strings(f, s1, "supervisor_input_names") == std::vector<std::string>{"F0"});
    CHECK(read_int(f, s1, "diverged") == 1);
    CHECK(read_int(f, s1, "optimum_ok") == 0);
    CHECK(read_string(f, s1, "note") == "DARE failed");
  }

  SECTION("time series hold the first `steps` rows, row-major") {
    const auto t = read_doubles(f, "/stages/0/t");
    CHECK(t.dims == Dims{4});
    CHECK(t.data == std::vector<double>{0.0, 0.01, 0.02, 0.03});
    const auto episode = read_dataset<int>(f, "/stages/0/episode", H5T_STD_I32LE, H5T_NATIVE_INT);
    CHECK(episode.dims == Dims{4});
    CHECK(episode.data == std::vector<int>{0, 0, 1, 1});
    const auto x = read_doubles(f, "/stages/0/x");
    CHECK(x.dims == Dims{4, 2});
    CHECK(x.data == std::vector<double>{0, 1, 10, 11, 20, 21, 30, 31});
    CHECK(read_doubles(f, "/stages/0/x_meas").data[3] == 11.5);
    const auto r = read_doubles(f, "/stages/0/r");
    CHECK(r.dims == Dims{4, 1});
    CHECK(r.data == std::vector<double>{1000, 1001, 1002, 1003});
    const auto u = read_doubles(f, "/stages/0/u");
    CHECK(u.dims == Dims{4, 2});
    CHECK(u.data[5] == -21.0);
    CHECK(read_doubles(f, "/stages/0/u_agent").data[5] == -21.5);
    const auto cost = read_doubles(f, "/stages/0/cost");
    CHECK(cost.data == std::vector<double>{100, 101, 102, 103});

    // p = 0 with r never allocated.
    CHECK(read_doubles(f, "/stages/1/r").dims == Dims{3, 0});
    CHECK(read_doubles(f, "/stages/1/u").dims == Dims{3, 1});
  }

  SECTION("kernel updates: H and K as written on paper") {
    const auto kt = read_doubles(f, "/stages/0/kernel/t");
    CHECK(kt.data == std::vector<double>{0.02, 0.04});
    const auto H = read_doubles(f, "/stages/0/kernel/H");
    REQUIRE(H.dims == Dims{2, 5, 5});
    // H[k][i][j] = 100 k + 10 i + j.
    CHECK(H.data[0 * 25 + 0 * 5 + 1] == 1.0);
    CHECK(H.data[0 * 25 + 1 * 5 + 0] == 10.0);
    CHECK(H.data[1 * 25 + 3 * 5 + 4] == 134.0);
    const auto K = read_doubles(f, "/stages/0/kernel/K");
    REQUIRE(K.dims == Dims{2, 2, 3});
    CHECK(K.data == std::vector<double>{1, 2, 3, 4, 5, 6, 11, 12, 13, 14, 15, 16});
    const auto status =
        read_dataset<int>(f, "/stages/0/kernel/status", H5T_STD_I32LE, H5T_NATIVE_INT);
    CHECK(status.data == std::vector<int>{0, 1});
    CHECK(read_doubles(f, "/stages/0/kernel/condition").data == std::vector<double>{1e3, 2e3});
    CHECK(read_doubles(f, "/stages/0/kernel/gain_error").data == std::vector<double>{0.5, 0.25});
    CHECK(read_doubles(f, "/stages/0/kernel/closed_loop_radius").data ==
          std::vector<double>{0.9, 0.91});

    // Without updates the extent is 0 but the kernel shape is kept: d = 3, m_a x (n+p) = 1 x 2.
    CHECK(read_doubles(f, "/stages/1/kernel/t").dims == Dims{0});
    CHECK(read_doubles(f, "/stages/1/kernel/H").dims == Dims{0, 3, 3});
    CHECK(read_doubles(f, "/stages/1/kernel/K").dims == Dims{0, 1, 2});
    CHECK(read_dataset<int>(f, "/stages/1/kernel/status", H5T_STD_I32LE, H5T_NATIVE_INT).dims ==
          Dims{0});
  }

  SECTION("matrices, optimum, supervisor, metrics") {
    const auto H0 = read_doubles(f, "/stages/0/initial_H");
    REQUIRE(H0.dims == Dims{5, 5});
    CHECK(H0.data[4] == 7.0);   // (0, 4)
    CHECK(H0.data[20] == 0.0);  // (4, 0)
    CHECK(read_doubles(f, "/stages/0/final_H").dims == Dims{5, 5});
    CHECK(read_doubles(f, "/stages/0/final_K").data == std::vector<double>{9, 8, 7, 6, 5, 4});
    CHECK(read_doubles(f, "/stages/1/final_K").dims == Dims{0, 0});
    const auto K = read_doubles(f, "/stages/0/optimum/K");
    CHECK(K.dims == Dims{2, 3});
    CHECK(K.data == std::vector<double>{0.1, 0.2, 0.3, 0.4, 0.5, 0.6});
    CHECK(read_doubles(f, "/stages/0/optimum/H").dims == Dims{5, 5});
    CHECK(read_doubles(f, "/stages/1/optimum/K").dims == Dims{0, 0});
    CHECK(read_doubles(f, "/stages/1/optimum/H").dims == Dims{0, 0});
    CHECK(read_doubles(f, "/stages/0/supervisor/K").dims == Dims{0, 3});
    const auto S = read_doubles(f, "/stages/1/supervisor/K");
    CHECK(S.dims == Dims{1, 2});
    CHECK(S.data == std::vector<double>{8.0, 9.0});
    CHECK(read_doubles(f, "/stages/0/metrics/tracking_rmse").data == std::vector<double>{0.25});
    CHECK(read_doubles(f, "/stages/1/metrics/tracking_rmse").dims == Dims{0});
  }

  SECTION("safety and sysid") {
    const auto mode0 =
        read_dataset<std::int8_t>(f, "/stages/0/safety/mode", H5T_STD_I8LE, H5T_NATIVE_INT8);
    CHECK(mode0.dims == Dims{4});
    CHECK(mode0.data == std::vector<std::int8_t>(4, -1));
    const auto mode1 =
        read_dataset<std::int8_t>(f, "/stages/1/safety/mode", H5T_STD_I8LE, H5T_NATIVE_INT8);
    CHECK(mode1.data == std::vector<std::int8_t>{-1, 0, 2});
    CHECK(read_doubles(f, "/stages/0/safety/sss_lower").dims == Dims{4, 0});
    CHECK(read_doubles(f, "/stages/0/safety/sss_upper").dims == Dims{4, 0});
    CHECK(read_doubles(f, "/stages/1/sysid/t").dims == Dims{0});
    // No identification in this record: S = 0 rows of 0 parameters.
    CHECK(read_doubles(f, "/stages/1/sysid/estimate").dims == Dims{0, 0});
    CHECK(read_doubles(f, "/stages/1/sysid/bound").dims == Dims{0, 0});
    CHECK(read_doubles(f, "/stages/1/sysid/coverage").dims == Dims{0});
  }
}

TEST_CASE("read_summary returns the stage metrics", "[io]") {
  const TempDir dir("summary");
  const std::string path = dir.file("run.h5");
  RunRecord run = make_record();
  run.complete = false;
  write_hdf5(run, path);
  const RunSummary summary = read_summary(path);
  CHECK(summary.seed == run.seed);
  CHECK(summary.config_name == "msd_test");
  CHECK_FALSE(summary.complete);
  REQUIRE(summary.stages.size() == 2);
  const StageSummary& a = summary.stages[0];
  CHECK(a.name == "a");
  CHECK(a.stabilising);
  CHECK(a.gain_error == 0.125);
  CHECK(a.fss_entries == 3);
  CHECK(a.interventions == 5000000000LL);
  CHECK(a.tracking_rmse == 0.25);
  CHECK(a.wall_seconds == 1.5);
  CHECK_FALSE(a.diverged);
  CHECK(a.sim_time == Approx(4 * 0.01));  // steps · dt
  CHECK(a.updates_accepted == 1);
  CHECK(a.rejected_rank_deficient == 0);
  CHECK(a.rejected_ill_conditioned == 1);
  CHECK(a.rejected_non_finite == 0);
  CHECK(a.rejected_singular_huu == 0);
  CHECK(a.rejected_indefinite_huu == 0);
  CHECK(a.filter_approve == 2);
  CHECK(a.filter_suggest == 1);
  CHECK(a.filter_backup == 0);
  CHECK(a.filter_last_resort == 6000000000LL);
  CHECK(summary.stages[1].name == "b (ρ)");
  CHECK(summary.stages[1].diverged);
  CHECK_FALSE(summary.stages[1].stabilising);
  CHECK(summary.stages[1].wall_seconds == 0.75);
}

TEST_CASE("read_summary rejects files that are not scl results", "[io]") {
  const TempDir dir("reject");
  CHECK_THROWS_AS(read_summary(dir.file("missing.h5")), RunError);

  const std::string text = dir.file("text.h5");
  std::ofstream(text) << "not hdf5\n";
  CHECK_THROWS_AS(read_summary(text), RunError);

  const std::string empty = dir.file("empty.h5");
  {
    Handle file(H5Fcreate(empty.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    REQUIRE(file.get() >= 0);
  }
  CHECK_THROWS_WITH(read_summary(empty), Catch::Contains("not an scl result") &&
                                             Catch::Contains("'scl_version' is missing"));
}

/// Offsets of the objects of the first global heap collection in `bytes`: {collection, objects}.
std::pair<std::size_t, std::vector<std::size_t>> global_heap(const std::string& bytes) {
  const std::size_t at = bytes.find("GCOL");
  REQUIRE(at != std::string::npos);
  const auto u64 = [&](std::size_t p) {
    std::uint64_t v = 0;
    for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(bytes[p + i]);
    return v;
  };
  const std::uint64_t size = u64(at + 8);
  std::vector<std::size_t> objects;
  for (std::uint64_t pos = 16; pos + 16 <= size;) {
    objects.push_back(at + pos);
    const unsigned index = static_cast<unsigned char>(bytes[at + pos]) |
                           static_cast<unsigned>(static_cast<unsigned char>(bytes[at + pos + 1])) << 8;
    const std::uint64_t object = u64(at + pos + 8);
    pos += index > 0 ? 16 + (object + 7) / 8 * 8 : object;
  }
  return {at, objects};
}

void put_u64(std::string& bytes, std::size_t at, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) bytes[at + i] = static_cast<char>((v >> (8 * i)) & 0xff);
}

TEST_CASE("read_summary rejects a corrupt global heap before libhdf5 loops on it", "[io]") {
  // libhdf5 1.10.8 steps through a global heap collection by each object's size: a free-space
  // object of size 0 is an endless loop inside H5Aread of any string attribute (found by
  // fuzz_hdf5_summary), a size past the collection an out-of-bounds read. read_summary's file
  // driver checks a collection before libhdf5 parses it. (A regression hangs: the io test has a
  // ctest timeout.)
  const TempDir dir("gheap");
  const std::string good = dir.file("good.h5");
  write_hdf5(make_record(), good);
  REQUIRE(read_summary(good).stages.size() == 2);
  const std::string bytes = slurp(good);
  const auto [collection, objects] = global_heap(bytes);
  REQUIRE(objects.size() >= 3);
  const auto write = [&](const std::string& name, const std::string& content) {
    std::ofstream(dir.file(name), std::ios::binary) << content;
    return dir.file(name);
  };

  SECTION("the fuzzer's reproducer") {
    const std::string repro = std::string(SCL_SOURCE_DIR) +
        "/tests/data/fuzz-corpus/crashes/fuzz_hdf5_summary/hang-h5hg-free-space-size-zero.h5";
    CHECK_THROWS_WITH(read_summary(repro),
                      Catch::Contains("not an scl result") &&
                          Catch::Contains("corrupt global heap collection at byte 2048") &&
                          Catch::Contains("libhdf5 would loop"));
  }
  SECTION("free space of size 0") {
    std::string bad = bytes;
    const std::size_t free_space = objects.back();
    REQUIRE(bad[free_space] == 0);  // index 0: the free space, last in the collection
    REQUIRE(bad[free_space + 1] == 0);
    put_u64(bad, free_space + 8, 0);
    CHECK_THROWS_WITH(read_summary(write("zero.h5", bad)), Catch::Contains("libhdf5 would loop"));
  }
  SECTION("an object that runs past the collection") {
    std::string bad = bytes;
    put_u64(bad, objects[1] + 8, 1u << 20);
    CHECK_THROWS_WITH(read_summary(write("long.h5", bad)), Catch::Contains("does not fit"));
    std::uint64_t size = 0;
    for (int i = 7; i >= 0; --i) size = (size << 8) | static_cast<unsigned char>(bytes[collection + 8 + i]);
    put_u64(bad, objects[1] + 8, size);  // fits the collection's size, not what is left of it
    CHECK_THROWS_WITH(read_summary(write("long2.h5", bad)), Catch::Contains("runs past the collection"));
  }
  SECTION("a collection that runs past the end of the file") {
    std::string bad = bytes;
    put_u64(bad, collection + 8, bytes.size());
    CHECK_THROWS_WITH(read_summary(write("past.h5", bad)), Catch::Contains("past the end of the file"));
  }
}

/// Rows [first, first + n) of `m` (all of them without columns).
RowMatrix rows_of(const RowMatrix& m, Eigen::Index first, Eigen::Index n) {
  return m.cols() == 0 ? RowMatrix(n, 0) : RowMatrix(m.middleRows(first, n));
}
template <class T>
std::vector<T> rows_of(const std::vector<T>& v, std::size_t first, std::size_t n, T absent) {
  if (v.size() < first + n) return std::vector<T>(n, absent);  // as write_hdf5: a constant
  return std::vector<T>(v.begin() + first, v.begin() + first + n);
}

/// Streams `run` through a ResultStream in blocks of `block` rows and updates, as the Recorder
/// does, the stream told to expect `extra` more rows of each series than it gets.
void stream_record(const RunRecord& run, const std::string& path, Eigen::Index block, std::int64_t extra) {
  ResultStream stream(path, std::uint64_t{16} << 20);
  for (std::size_t i = 0; i < run.stages.size(); ++i) {
    const StageRecord& s = run.stages[i];
    const Eigen::Index rows = s.record.rows(s.steps);
    const experiment::StreamExpectation expect{rows + extra, s.sysid_rows + extra,
                                               static_cast<std::int64_t>(s.updates.size()) + extra};
    stream.begin_stage(static_cast<int>(i), s, expect);
    for (Eigen::Index first = 0; first < rows; first += block) {
      const Eigen::Index n = std::min(block, rows - first);
      const auto f = static_cast<std::size_t>(first), c = static_cast<std::size_t>(n);
      StageRecord b;
      b.t = s.t.segment(first, n);
      b.episode = s.episode.segment(first, n);
      b.cost = s.cost.segment(first, n);
      b.x = rows_of(s.x, first, n);
      b.x_meas = rows_of(s.x_meas, first, n);
      b.r = rows_of(s.r, first, n);
      b.u = rows_of(s.u, first, n);
      b.u_agent = rows_of(s.u_agent, first, n);
      b.sss_lower = rows_of(s.sss_lower, first, n);
      b.sss_upper = rows_of(s.sss_upper, first, n);
      b.safety_mode = rows_of(s.safety_mode, f, c, std::int8_t{-1});
      const bool steps_ok = s.backup_steps_left.size() >= static_cast<std::size_t>(rows);
      b.backup_steps_left = rows_of(steps_ok ? s.backup_steps_left : std::vector<std::int32_t>{}, f, c, 0);
      b.candidates_tried = rows_of(steps_ok ? s.candidates_tried : std::vector<std::int32_t>{}, f, c, 0);
      b.backup_index = rows_of(steps_ok ? s.backup_index : std::vector<std::int32_t>{}, f, c, 0);
      b.backup_source = rows_of(s.backup_source, f, c, std::int8_t{0});
      stream.steps(b, n);
    }
    for (std::int64_t first = 0; first < s.sysid_rows; first += block) {
      const std::int64_t n = std::min<std::int64_t>(block, s.sysid_rows - first);
      StageRecord b;
      b.sysid_t.assign(s.sysid_t.begin() + first, s.sysid_t.begin() + first + n);
      b.sysid_coverage.assign(s.sysid_coverage.begin() + first, s.sysid_coverage.begin() + first + n);
      b.sysid_estimate = rows_of(s.sysid_estimate, first, n);
      b.sysid_bound = rows_of(s.sysid_bound, first, n);
      stream.identifications(b, n);
    }
    for (std::size_t first = 0; first < s.updates.size(); first += static_cast<std::size_t>(block)) {
      const std::size_t n = std::min(static_cast<std::size_t>(block), s.updates.size() - first);
      StageRecord b;
      b.updates.assign(s.updates.begin() + first, s.updates.begin() + first + n);
      stream.updates(b, n);
    }
    stream.end_stage(static_cast<int>(i), s);
  }
  stream.commit(run);
}

TEST_CASE("a ResultStream writes write_hdf5's values and data_sha256, in any blocks", "[io][stream]") {
  const TempDir dir("stream");
  const RunRecord run = make_record();
  write_hdf5(run, dir.file("memory.h5"));
  const RunSummary memory = read_summary(dir.file("memory.h5"));
  // Blocks of 1 and 2 rows (chunk-aligned or not), all at once; the expected extents met, or not
  // (the digest then re-read from the file).
  for (const Eigen::Index block : {1, 2, 100})
    for (const std::int64_t extra : {0, 3}) {
      INFO("block " << block << ", extra " << extra);
      const std::string out = dir.file("s" + std::to_string(block) + "-" + std::to_string(extra) + ".h5");
      stream_record(run, out, block, extra);
      const RunSummary streamed = read_summary(out);
      CHECK(streamed.data_sha256 == memory.data_sha256);
      CHECK(streamed.config_sha256 == memory.config_sha256);
      CHECK(streamed.stages.size() == memory.stages.size());
      CHECK(verify_result(out).empty());
    }
  CHECK(temporaries(dir.path).empty());
}

TEST_CASE("write_hdf5's long series read back as written", "[io]") {
  // Series of many rows (beyond make_record's few) through the in-memory file's settings (no
  // sieve buffer, the image written from the core driver's memory): data_sha256, of the record's
  // bytes, must be the file's (verify_result re-reads every dataset) and the streamed file's,
  // and the bytes the same from one write to the next.
  const TempDir dir("long");
  RunRecord run = make_record();
  StageRecord& a = run.stages[0];
  const Eigen::Index rows = 5000;  // x: 5000 x 2 doubles, 80 KB
  a.steps = rows;
  resize_series(a, rows);
  for (Eigen::Index k = 0; k < rows; ++k) {
    a.t(k) = 0.01 * static_cast<double>(k);
    a.episode(k) = static_cast<int>(k / 100);
    a.cost(k) = 1.0 / static_cast<double>(k + 1);
    for (int j = 0; j < 2; ++j) {
      a.x(k, j) = std::sin(0.001 * static_cast<double>(k) + j);
      a.x_meas(k, j) = a.x(k, j) + 0.5;
      a.u(k, j) = -a.x(k, j);
      a.u_agent(k, j) = -a.x(k, j) - 0.5;
    }
    a.r(k, 0) = 1000.0 + static_cast<double>(k);
  }
  write_hdf5(run, dir.file("a.h5"));
  write_hdf5(run, dir.file("b.h5"));
  CHECK(verify_result(dir.file("a.h5")).empty());
  CHECK(slurp(dir.file("a.h5")) == slurp(dir.file("b.h5")));
  stream_record(run, dir.file("s.h5"), 1000, 0);
  CHECK(read_summary(dir.file("s.h5")).data_sha256 == read_summary(dir.file("a.h5")).data_sha256);
  CHECK(temporaries(dir.path).empty());
}

TEST_CASE("write_hdf5 is deterministic", "[io]") {
  const TempDir dir("determinism");
  const RunRecord run = make_record();
  write_hdf5(run, dir.file("a.h5"));
  write_hdf5(run, dir.file("b.h5"));
  const std::string a = slurp(dir.file("a.h5"));
  CHECK(!a.empty());
  CHECK(a == slurp(dir.file("b.h5")));
}

TEST_CASE("concurrent writes (as in a sweep) give correct files", "[io]") {
  const TempDir dir("threads");
  std::vector<RunRecord> runs(4, make_record());
  for (std::size_t i = 0; i < runs.size(); ++i) runs[i].seed = i;
  std::vector<std::thread> pool;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    pool.emplace_back([&, i] { write_hdf5(runs[i], dir.file(std::to_string(i) + ".h5")); });
  }
  for (auto& thread : pool) thread.join();
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const RunSummary summary = read_summary(dir.file(std::to_string(i) + ".h5"));
    CHECK(summary.seed == i);
    CHECK(summary.stages.size() == 2);
  }
  CHECK(temporaries(dir.path).empty());
}

TEST_CASE("a zero-step stage and an empty run are written", "[io]") {
  const TempDir dir("empty");
  RunRecord run = make_record();
  run.stages[1].steps = 0;
  run.stages[1].x.resize(0, 2);
  write_hdf5(run, dir.file("zero.h5"));
  {
    const Handle file = open_file(dir.file("zero.h5"));
    CHECK(read_doubles(file.get(), "/stages/1/x").dims == Dims{0, 2});
    CHECK(read_doubles(file.get(), "/stages/1/t").dims == Dims{0});
    CHECK(read_doubles(file.get(), "/stages/1/safety/sss_lower").dims == Dims{0, 0});
  }
  run.stages.clear();
  write_hdf5(run, dir.file("none.h5"));
  CHECK(read_summary(dir.file("none.h5")).stages.empty());
}

TEST_CASE("a failed write leaves nothing behind and keeps an existing file", "[io]") {
  const TempDir dir("failure");
  const RunRecord run = make_record();

  SECTION("missing directory") {
    const std::string path = dir.file("no/such/dir/run.h5");
    CHECK_THROWS_WITH(write_hdf5(run, path),
                      Catch::Contains(path) && Catch::Contains("No such file or directory"));
    CHECK_FALSE(fs::exists(dir.path / "no"));
  }

  SECTION("the temporary cannot be created; the existing result survives") {
    const std::string path = dir.file("run.h5");
    std::ofstream(path) << "previous result";
    // A directory where the temporary would go makes H5Fcreate fail.
    const fs::path blocker = path + ".tmp." + std::to_string(::getpid());
    fs::create_directory(blocker);
    CHECK_THROWS_AS(write_hdf5(run, path), RunError);
    CHECK(slurp(path) == "previous result");
    CHECK(fs::is_directory(blocker));  // not ours, not removed
    fs::remove(blocker);
    CHECK(temporaries(dir.path).empty());
  }

  SECTION("HDF5 fails half-way; no handle leaks, error printing is restored") {
    const std::string path = dir.file("run.h5");
    std::ofstream(path) << "previous result";
    RunRecord big = run;
    // More names than fit the 64 KiB object header message limit of the default file format.
    big.stages[1].state_names.assign(5000, "x");
    H5E_auto2_t func_before = nullptr;
    void* data_before = nullptr;
    H5Eget_auto2(H5E_DEFAULT, &func_before, &data_before);
    CHECK_THROWS_WITH(write_hdf5(big, path),
                      Catch::Contains("/stages/1: write attribute 'state_names'") &&
                          Catch::Contains("object header message is too large"));
    CHECK(slurp(path) == "previous result");
    CHECK(temporaries(dir.path).empty());
    CHECK(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL) == 0);
    H5E_auto2_t func_after = nullptr;
    void* data_after = nullptr;
    H5Eget_auto2(H5E_DEFAULT, &func_after, &data_after);
    CHECK(func_after == func_before);
    CHECK(data_after == data_before);
  }

  SECTION("rename fails") {
    const std::string path = dir.file("taken");
    fs::create_directories(fs::path(path) / "child");  // a non-empty directory cannot be replaced
    CHECK_THROWS_WITH(write_hdf5(run, path), Catch::Contains("rename"));
    CHECK(fs::is_directory(fs::path(path) / "child"));
    CHECK(temporaries(dir.path).empty());
  }

  SECTION("inconsistent record") {
    const std::string path = dir.file("run.h5");
    std::ofstream(path) << "previous result";
    RunRecord bad = run;
    bad.stages[1].x.resize(2, 2);  // fewer rows than steps = 3
    CHECK_THROWS_WITH(write_hdf5(bad, path),
                      Catch::Contains("stages[1].x has 2 rows, expected at least steps = 3"));
    bad = run;
    bad.stages[0].updates[1].K.resize(1, 3);
    CHECK_THROWS_WITH(write_hdf5(bad, path), Catch::Contains("stages[0].updates[1].K is 1x3"));
    CHECK(slurp(path) == "previous result");
    CHECK(temporaries(dir.path).empty());
  }
}

TEST_CASE("ensure_writable creates directories and reports unwritable ones", "[io]") {
  const TempDir dir("writable");
  const fs::path nested = dir.path / "a" / "b";
  ensure_writable((nested / "run.h5").string());
  CHECK(fs::is_directory(nested));
  CHECK(fs::is_empty(nested));  // the probe is gone

  // A regular file in the way cannot become a directory, whoever runs the test.
  const std::string blocker = dir.file("file");
  std::ofstream(blocker) << "x";
  const std::string under = blocker + "/sub";
  CHECK_THROWS_AS(ensure_writable(under + "/run.h5"), InputError);
  CHECK_THROWS_WITH(ensure_writable(under + "/run.h5"),
                    Catch::StartsWith(under + ": output directory cannot be written: "));

  if (::geteuid() != 0) {  // root ignores permissions
    const fs::path locked = dir.path / "locked";
    fs::create_directory(locked);
    fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
    CHECK_THROWS_WITH(ensure_writable((locked / "run.h5").string()),
                      Catch::Contains("Permission denied"));
    fs::permissions(locked, fs::perms::owner_all);
  }
}

}  // namespace
}  // namespace scl::io
