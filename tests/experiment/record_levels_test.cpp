// Record levels (issue 25): a decimated record is every N-th row of the full one, bitwise; a
// summary record keeps the full record's metrics, update history and final kernel, bitwise; and
// the level does not change what is simulated.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "config/loader.hpp"
#include "experiment/run.hpp"
#include "experiment/stages.hpp"
#include "shipped_configs.hpp"
#include "io/hdf5_writer.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

template <class M>
bool same_bits(const M& a, const M& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j)
      if (!same_bits(static_cast<double>(a(i, j)), static_cast<double>(b(i, j)))) return false;
  return true;
}

RecordSpec decimated(std::int64_t every) {
  RecordSpec r;
  r.level = RecordLevel::kDecimated;
  r.every = every;
  return r;
}

RecordSpec summary() {
  RecordSpec r;
  r.level = RecordLevel::kSummary;
  return r;
}

/// Every StageMetrics field but wall_seconds, bitwise.
void check_same_metrics(const StageMetrics& a, const StageMetrics& b) {
  CHECK(a.stabilising == b.stabilising);
  CHECK(same_bits(a.gain_error, b.gain_error));
  CHECK(a.fss_entries == b.fss_entries);
  CHECK(a.interventions == b.interventions);
  CHECK(a.fss_entries_unfiltered == b.fss_entries_unfiltered);
  CHECK(a.fss_entries_certified == b.fss_entries_certified);
  CHECK(same_bits(a.first_model_time, b.first_model_time));
  CHECK(same_bits(a.hold_release_time, b.hold_release_time));
  CHECK(a.held_steps == b.held_steps);
  CHECK(a.prior_conflicts == b.prior_conflicts);
  CHECK(same_bits(a.sysid_coverage, b.sysid_coverage));
  CHECK(same_bits(a.tracking_rmse, b.tracking_rmse));
  CHECK(same_bits(a.tracking_rmse_per_signal, b.tracking_rmse_per_signal));
  CHECK(same_bits(a.closed_loop_radius, b.closed_loop_radius));
  CHECK(a.updates_accepted == b.updates_accepted);
  CHECK(a.updates_rejected == b.updates_rejected);
  CHECK(a.rejected_rank_deficient == b.rejected_rank_deficient);
  CHECK(a.rejected_ill_conditioned == b.rejected_ill_conditioned);
  CHECK(a.rejected_non_finite == b.rejected_non_finite);
  CHECK(a.rejected_singular_huu == b.rejected_singular_huu);
  CHECK(a.rejected_indefinite_huu == b.rejected_indefinite_huu);
  CHECK(a.filter_approve == b.filter_approve);
  CHECK(a.filter_suggest == b.filter_suggest);
  CHECK(a.filter_backup == b.filter_backup);
  CHECK(a.filter_last_resort == b.filter_last_resort);
  CHECK(a.optimum_ok == b.optimum_ok);
  CHECK(a.diverged == b.diverged);
  CHECK(a.note == b.note);
}

/// What every level keeps: metrics, update history, kernels, gains, the final model.
void check_same_outcome(const StageRecord& full, const StageRecord& other) {
  CHECK(other.steps == full.steps);
  check_same_metrics(full.metrics, other.metrics);
  if (other.record.per_update_matrices()) {
    CHECK(other.history.t.empty());
    REQUIRE(other.updates.size() == full.updates.size());
    for (std::size_t i = 0; i < full.updates.size(); ++i) {
      const KernelUpdate &a = full.updates[i], &b = other.updates[i];
      CHECK(same_bits(a.t, b.t));
      CHECK(a.status == b.status);
      CHECK(same_bits(a.condition, b.condition));
      CHECK(a.rank == b.rank);
      CHECK(same_bits(a.gain_error, b.gain_error));
      CHECK(same_bits(a.closed_loop_radius, b.closed_loop_radius));
      CHECK(same_bits(a.H, b.H));
      CHECK(same_bits(a.K, b.K));
    }
  } else {  // summary: the compact history of the same updates
    CHECK(other.updates.empty());
    const auto& h = other.history;
    REQUIRE(h.t.size() == full.updates.size());
    REQUIRE(h.status.size() == full.updates.size());
    REQUIRE(h.gain_error.size() == full.updates.size());
    for (std::size_t i = 0; i < full.updates.size(); ++i) {
      CHECK(same_bits(h.t[i], full.updates[i].t));
      CHECK(h.status[i] == full.updates[i].status);
      CHECK(same_bits(h.gain_error[i], full.updates[i].gain_error));
    }
  }
  CHECK(same_bits(full.initial_H, other.initial_H));
  CHECK(same_bits(full.final_H, other.final_H));
  CHECK(same_bits(full.final_K, other.final_K));
  CHECK(same_bits(full.optimum_K, other.optimum_K));
  CHECK(same_bits(full.supervisor_K, other.supervisor_K));
  CHECK(full.final_model.valid == other.final_model.valid);
  if (full.final_model.valid) {
    CHECK(same_bits(full.final_model.A, other.final_model.A));
    CHECK(same_bits(full.final_model.dA, other.final_model.dA));
    CHECK(same_bits(full.final_model.B, other.final_model.B));
    CHECK(same_bits(full.final_model.dB, other.final_model.dB));
  }
}

/// Row j of the decimated record is row j·N of the full one, for every per-step series, and
/// its identification rows are every N-th of the full record's.
void check_decimated_rows(const StageRecord& full, const StageRecord& dec) {
  const std::int64_t N = dec.record.every;
  const std::int64_t rows = dec.record.rows(dec.steps);
  REQUIRE(rows == (full.steps + N - 1) / N);
  REQUIRE(dec.t.size() >= rows);
  for (std::int64_t j = 0; j < rows; ++j) {
    const std::int64_t k = j * N;
    INFO("row " << j << " = step " << k);
    REQUIRE(same_bits(dec.t(j), full.t(k)));
    REQUIRE(dec.episode(j) == full.episode(k));
    REQUIRE(same_bits(dec.cost(j), full.cost(k)));
    REQUIRE(same_bits(RowMatrix(dec.x.row(j)), RowMatrix(full.x.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.x_meas.row(j)), RowMatrix(full.x_meas.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.r.row(j)), RowMatrix(full.r.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.u.row(j)), RowMatrix(full.u.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.u_agent.row(j)), RowMatrix(full.u_agent.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.sss_lower.row(j)), RowMatrix(full.sss_lower.row(k))));
    REQUIRE(same_bits(RowMatrix(dec.sss_upper.row(j)), RowMatrix(full.sss_upper.row(k))));
    const auto jj = static_cast<std::size_t>(j), kk = static_cast<std::size_t>(k);
    REQUIRE(dec.safety_mode[jj] == full.safety_mode[kk]);
    REQUIRE(dec.backup_steps_left[jj] == full.backup_steps_left[kk]);
    REQUIRE(dec.candidates_tried[jj] == full.candidates_tried[kk]);
    REQUIRE(dec.backup_index[jj] == full.backup_index[kk]);
    REQUIRE(dec.backup_source[jj] == full.backup_source[kk]);
  }
  REQUIRE(dec.sysid_rows == (full.sysid_rows + N - 1) / N);
  for (std::int64_t j = 0; j < dec.sysid_rows; ++j) {
    const auto jj = static_cast<std::size_t>(j), kk = static_cast<std::size_t>(j * N);
    REQUIRE(same_bits(dec.sysid_t[jj], full.sysid_t[kk]));
    REQUIRE(same_bits(dec.sysid_coverage[jj], full.sysid_coverage[kk]));
    REQUIRE(same_bits(RowMatrix(dec.sysid_estimate.row(j)), RowMatrix(full.sysid_estimate.row(j * N))));
    REQUIRE(same_bits(RowMatrix(dec.sysid_bound.row(j)), RowMatrix(full.sysid_bound.row(j * N))));
  }
}


}  // namespace

TEST_CASE("record levels: decimated rows are the full record's every N-th, bitwise",
          "[experiment][record]") {
  StageSpec spec = scl_test::safe_one_mass_stage();
  spec.episodes = 2;  // offline: episode resets inside the series
  const StageRecord full = run_stage(spec, StageContext{});
  REQUIRE(full.steps == 2 * spec.steps());
  REQUIRE(full.sysid_rows > 10);
  for (const std::int64_t every : {1, 2, 7, 1000, 5000}) {
    INFO("every " << every);
    spec.record = decimated(every);
    const StageRecord dec = run_stage(spec, StageContext{});
    CHECK(dec.record == spec.record);
    check_same_outcome(full, dec);
    check_decimated_rows(full, dec);
  }
}

TEST_CASE("record levels: a summary record keeps the full record's outcome and no series",
          "[experiment][record]") {
  StageSpec spec = scl_test::safe_one_mass_stage();
  const StageRecord full = run_stage(spec, StageContext{});
  spec.record = summary();
  const StageRecord sum = run_stage(spec, StageContext{});
  check_same_outcome(full, sum);
  CHECK(sum.t.size() == 0);
  CHECK(sum.x.rows() == 0);
  CHECK(sum.x.cols() == full.x.cols());  // the shapes still say what a row would be
  CHECK(sum.safety_mode.empty());
  CHECK(sum.sysid_rows == 0);
  CHECK(sum.record.rows(sum.steps) == 0);
}

TEST_CASE("record levels: the shipped configs' metrics and files agree across levels",
          "[experiment][record]") {
  namespace fs = std::filesystem;
  const std::vector<fs::path> configs = scl_test::shipped_configs();
  REQUIRE(configs.size() >= 9);
  const fs::path dir = fs::temp_directory_path() / "scl-record-levels-test";
  fs::create_directories(dir);
  for (const fs::path& file : configs) {
    INFO(file.string());
    RunSpec spec = config::load_file(file.string());
    // Short stages keep the test fast; long enough for updates, models and filter decisions.
    // scripts/record-levels-check compares the full-length runs' files.
    for (auto& s : spec.stages) {
      s.duration = std::min(s.duration, 6.0);
      s.rmse_after = std::min(s.rmse_after, 0.5 * s.duration);
    }
    const RunRecord full = run(spec, "test");
    RunSpec dec_spec = spec, sum_spec = spec;
    for (auto& s : dec_spec.stages) s.record = decimated(9);
    for (auto& s : sum_spec.stages) s.record = summary();
    const RunRecord dec = run(dec_spec, "test"), sum = run(sum_spec, "test");
    REQUIRE(dec.stages.size() == full.stages.size());
    REQUIRE(sum.stages.size() == full.stages.size());
    for (std::size_t i = 0; i < full.stages.size(); ++i) {
      INFO("stage " << i);
      check_same_outcome(full.stages[i], dec.stages[i]);
      check_decimated_rows(full.stages[i], dec.stages[i]);
      check_same_outcome(full.stages[i], sum.stages[i]);
    }
    // The files: the same metrics read back, each saying its level; the summary file small.
    const std::string stem = file.stem().string();
    const std::string pf = (dir / (stem + "-full.h5")).string(),
                      pd = (dir / (stem + "-dec.h5")).string(),
                      ps = (dir / (stem + "-sum.h5")).string();
    io::write_hdf5(full, pf);
    io::write_hdf5(dec, pd);
    io::write_hdf5(sum, ps);
    CHECK(io::verify_result(pd).empty());
    CHECK(io::verify_result(ps).empty());
    const io::RunSummary a = io::read_summary(pf), b = io::read_summary(pd), c = io::read_summary(ps);
    REQUIRE(a.stages.size() == c.stages.size());
    CHECK(a.record_level == "full");
    CHECK(b.record_level == "decimated");
    CHECK(c.record_level == "summary");
    for (std::size_t i = 0; i < a.stages.size(); ++i) {
      for (const io::RunSummary* other : {&b, &c}) {
        const io::StageSummary &x = a.stages[i], &y = other->stages[i];
        CHECK(x.stabilising == y.stabilising);
        CHECK(same_bits(x.gain_error, y.gain_error));
        CHECK(x.fss_entries == y.fss_entries);
        CHECK(x.interventions == y.interventions);
        CHECK(x.fss_entries_certified == y.fss_entries_certified);
        CHECK(same_bits(x.tracking_rmse, y.tracking_rmse));
        CHECK(same_bits(x.sim_time, y.sim_time));
        CHECK(x.updates_accepted == y.updates_accepted);
        CHECK(x.filter_approve + x.filter_suggest + x.filter_backup + x.filter_last_resort ==
              y.filter_approve + y.filter_suggest + y.filter_backup + y.filter_last_resort);
      }
      CHECK(c.stages[i].record_every == 1);
      CHECK(b.stages[i].record_every == 9);
    }
    CHECK(fs::file_size(ps) < fs::file_size(pf));
    for (const auto& p : {pf, pd, ps}) fs::remove(p);
  }
  fs::remove_all(dir);
}
