#include "experiment/recorder.hpp"

#include <catch2/catch.hpp>
#include <fstream>
#include <sstream>

#include "experiment/stage_runner.hpp"
#include "experiment/stages.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

std::string results_page() {
  std::ifstream in(std::string(SCL_SOURCE_DIR) + "/docs/results.md");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The HDF5 layout section of docs/results.md.
std::string layout_section() {
  const std::string text = results_page();
  const auto begin = text.find("## HDF5 layout");
  const auto end = text.find("\n## ", begin + 1);
  REQUIRE(begin != std::string::npos);
  return text.substr(begin, end - begin);
}


struct Parts {
  explicit Parts(const StageSpec& spec)
      : env(spec, 1, 0),
        agent(spec, env, nullptr, 1, 0),
        safety(make_safety_filter(spec, agent.task(), env, 1, 0)),
        handoff(spec, agent.task(), agent.supervisor_K(), *safety.filter),
        rec(spec, 1, 0, env, agent, safety, handoff) {}
  Environment env;
  LearningAgent agent;
  SafetySetup safety;
  ModelHandoff handoff;
  Recorder rec;
};

}  // namespace

TEST_CASE("recorder: a stage's record has the documented HDF5 layout", "[experiment]") {
  const StageSpec spec = scl_test::safe_one_mass_stage();
  const StageRecord rec = run_stage(spec, StageContext{});
  const std::string layout = layout_section();
  const Eigen::Index N = rec.steps, n = 2, p = 2, m = 1, ma = 1, d = n + p + ma, r = 1;
  REQUIRE(N == spec.steps());
  const auto documented = [&](const std::string& name) {
    INFO(name);
    CHECK(layout.find("`" + name + "`") != std::string::npos);
  };
  const auto shape = [&](const std::string& name, Eigen::Index rows, Eigen::Index cols,
                         Eigen::Index want_rows, Eigen::Index want_cols) {
    documented(name);
    INFO(name);
    CHECK(rows == want_rows);
    CHECK(cols == want_cols);
  };
  shape("t", rec.t.size(), 1, N, 1);
  shape("episode", rec.episode.size(), 1, N, 1);
  shape("x", rec.x.rows(), rec.x.cols(), N, n);
  shape("x_meas", rec.x_meas.rows(), rec.x_meas.cols(), N, n);
  shape("r", rec.r.rows(), rec.r.cols(), N, p);
  shape("u", rec.u.rows(), rec.u.cols(), N, m);
  shape("u_agent", rec.u_agent.rows(), rec.u_agent.cols(), N, m);
  shape("cost", rec.cost.size(), 1, N, 1);
  shape("initial_H", rec.initial_H.rows(), rec.initial_H.cols(), d, d);
  shape("optimum/H", rec.optimum_H.rows(), rec.optimum_H.cols(), d, d);
  shape("optimum/K", rec.optimum_K.rows(), rec.optimum_K.cols(), ma, n + p);
  shape("supervisor/K", rec.supervisor_K.rows(), rec.supervisor_K.cols(), 0, n + p);
  shape("metrics/tracking_rmse", rec.metrics.tracking_rmse_per_signal.size(), 1, 1, 1);
  shape("safety/mode", static_cast<Eigen::Index>(rec.safety_mode.size()), 1, N, 1);
  shape("safety/sss_lower", rec.sss_lower.rows(), rec.sss_lower.cols(), N, r);
  shape("safety/sss_upper", rec.sss_upper.rows(), rec.sss_upper.cols(), N, r);
  shape("safety/backup_steps_left", static_cast<Eigen::Index>(rec.backup_steps_left.size()), 1, N,
        1);
  shape("safety/backup_index", static_cast<Eigen::Index>(rec.backup_index.size()), 1, N, 1);
  shape("safety/candidates_tried", static_cast<Eigen::Index>(rec.candidates_tried.size()), 1, N, 1);
  const auto S = rec.sysid_rows;
  const Eigen::Index P = n * (n + m) + p * p;
  REQUIRE(S > 0);
  CHECK(S == N / spec.sysid.record_every);
  shape("sysid/t", static_cast<Eigen::Index>(rec.sysid_t.size()), 1, S, 1);
  shape("sysid/estimate", rec.sysid_estimate.rows(), rec.sysid_estimate.cols(), S + 1, P);
  shape("sysid/bound", rec.sysid_bound.rows(), rec.sysid_bound.cols(), S + 1, P);
  shape("sysid/coverage", static_cast<Eigen::Index>(rec.sysid_coverage.size()), 1, S, 1);
  CHECK(rec.sysid_names.size() == static_cast<std::size_t>(P));
  documented("kernel/t");
  documented("kernel/H");
  REQUIRE_FALSE(rec.updates.empty());
  for (const KernelUpdate& up : rec.updates) {
    CHECK(up.H.rows() == d);
    CHECK(up.H.cols() == d);
    CHECK(up.K.rows() == ma);
    CHECK(up.K.cols() == n + p);
  }
  CHECK(rec.metrics.updates_accepted + rec.metrics.updates_rejected ==
        static_cast<std::int64_t>(rec.updates.size()));
  for (const char* attr :
       {"state_names", "input_names", "reference_names", "agent_input_names", "kernel_names",
        "tracking_names", "supervisor_input_names", "fss_entries_unfiltered",
        "fss_entries_certified", "first_model_time", "sysid_coverage", "rejected_rank_deficient",
        "rejected_ill_conditioned", "rejected_non_finite", "rejected_singular_H_uu",
        "rejected_indefinite_H_uu", "filter_approve", "filter_suggest", "filter_backup",
        "filter_last_resort"})
    documented(attr);
  CHECK(rec.restricted_names == std::vector<std::string>{"m3.x"});
  CHECK(rec.tracking_names == std::vector<std::string>{"m3.x-ref"});
  CHECK(rec.metrics.first_model_time > 0.0);
  // SHERPA is inactive until the first model, then decides.
  const auto first_model_step = static_cast<std::size_t>(rec.metrics.first_model_time / spec.dt);
  CHECK(rec.safety_mode.front() == -1);
  CHECK(rec.safety_mode.back() >= 0);
  CHECK(rec.safety_mode[first_model_step + 1] >= 0);
}

TEST_CASE("recorder: FSS steps are counted before a model, with the filter and after a certificate",
          "[experiment]") {
  StageSpec spec = scl_test::safe_one_mass_stage();
  spec.initial_state = {{{"m3.x"}, 0.6, 0.6}};  // beyond the fatal bound 0.5
  Parts parts(spec);
  Recorder& rec = parts.rec;
  Environment& env = parts.env;
  Eigen::VectorXd y(4), u = Eigen::VectorXd::Zero(1);
  env.reset(y);
  REQUIRE(env.in_fatal_set());
  safety::Decision d;  // inactive
  rec.proposal(0, u);
  rec.step(0, 0.0, 0, env, y, u, 1.0, d);
  d.mode = safety::Mode::kLastResort;  // active, nothing certified yet
  rec.step(1, 0.01, 0, env, y, u, 1.0, d);
  d.mode = safety::Mode::kApprove;
  rec.step(2, 0.02, 0, env, y, u, 1.0, d);
  d.mode = safety::Mode::kBackup;  // after a certificate
  rec.step(3, 0.03, 0, env, y, u, 1.0, d);
  const StageRecord out =
      rec.finish(4, parts.agent, parts.handoff, std::chrono::steady_clock::now());
  CHECK(out.steps == 4);
  CHECK(out.metrics.fss_entries == 4);
  CHECK(out.metrics.fss_entries_unfiltered == 1);
  CHECK(out.metrics.fss_entries_certified == 2);
  CHECK(out.metrics.interventions == 2);  // last resort and backup
  CHECK(out.safety_mode[0] == -1);
  CHECK(out.safety_mode[2] == 0);
  CHECK(out.x(0, 0) == 0.6);
  CHECK(out.t(3) == 0.03);
  // RMSE over the four steps of the one tracked error m3.x - ref.
  const double e = out.x(0, 0) - out.r(0, 0);
  CHECK(out.metrics.tracking_rmse == Approx(std::abs(e)).epsilon(1e-14));
  CHECK(out.updates.empty());
  CHECK(out.initial_H == parts.agent.initial_H());
}

TEST_CASE("recorder: filter modes and rejected updates are counted by kind", "[experiment]") {
  StageSpec spec = scl_test::safe_one_mass_stage();
  Parts parts(spec);
  Recorder& rec = parts.rec;
  Eigen::VectorXd y(4), u = Eigen::VectorXd::Zero(1);
  parts.env.reset(y);
  const safety::Mode modes[] = {safety::Mode::kInactive, safety::Mode::kApprove,
                                safety::Mode::kApprove,  safety::Mode::kSuggest,
                                safety::Mode::kBackup,   safety::Mode::kLastResort,
                                safety::Mode::kLastResort, safety::Mode::kLastResort};
  std::int64_t k = 0;
  for (const safety::Mode mode : modes) {
    safety::Decision d;
    d.mode = mode;
    rec.proposal(k, u);
    rec.step(k, 0.01 * static_cast<double>(k), 0, parts.env, y, u, 1.0, d);
    ++k;
  }
  const agent::UpdateStatus statuses[] = {
      agent::UpdateStatus::kAccepted,       agent::UpdateStatus::kRankDeficient,
      agent::UpdateStatus::kIllConditioned, agent::UpdateStatus::kIllConditioned,
      agent::UpdateStatus::kNonFinite,      agent::UpdateStatus::kSingularHuu,
      agent::UpdateStatus::kIndefiniteHuu,  agent::UpdateStatus::kIndefiniteHuu,
      agent::UpdateStatus::kIndefiniteHuu};
  for (const agent::UpdateStatus s : statuses) {
    agent::UpdateOutcome o;
    o.status = s;
    rec.update(0.01, o, parts.agent);
  }
  const StageRecord out = rec.finish(k, parts.agent, parts.handoff, std::chrono::steady_clock::now());
  const StageMetrics& m = out.metrics;
  CHECK(m.filter_approve == 2);
  CHECK(m.filter_suggest == 1);
  CHECK(m.filter_backup == 1);
  CHECK(m.filter_last_resort == 3);  // the inactive step is in none of them
  CHECK(m.interventions == 5);
  CHECK(m.updates_accepted == 1);
  CHECK(m.updates_rejected == 8);
  CHECK(m.rejected_rank_deficient == 1);
  CHECK(m.rejected_ill_conditioned == 2);
  CHECK(m.rejected_non_finite == 1);
  CHECK(m.rejected_singular_huu == 1);
  CHECK(m.rejected_indefinite_huu == 3);
  CHECK(m.rejected_rank_deficient + m.rejected_ill_conditioned + m.rejected_non_finite +
            m.rejected_singular_huu + m.rejected_indefinite_huu ==
        m.updates_rejected);
}

TEST_CASE("recorder: the mode counts of a SHERPA stage add up to its active steps", "[experiment]") {
  const StageRecord rec = run_stage(scl_test::safe_one_mass_stage(), StageContext{});
  std::int64_t active = 0, certified = 0;
  for (const std::int8_t mode : rec.safety_mode) {
    active += mode >= 0;
    certified += mode == 0 || mode == 1;
  }
  const StageMetrics& m = rec.metrics;
  REQUIRE(active > 0);
  CHECK(m.filter_approve + m.filter_suggest + m.filter_backup + m.filter_last_resort == active);
  CHECK(m.filter_approve + m.filter_suggest == certified);
  CHECK(m.filter_suggest + m.filter_backup + m.filter_last_resort == m.interventions);
}
