// The hot loops do not allocate (STYLE "Hot loops"; SPEC §5–6). This binary compiles lib/ again
// with EIGEN_RUNTIME_NO_MALLOC and an always-active eigen_assert (alloc_guard.hpp, force-included
// into every translation unit) and replaces the global operator new with a counter, so inside a
// NoAllocation scope both an Eigen heap allocation and any other one (std::vector growth,
// std::string, std::function, ...) are counted and reported with a backtrace.
//
// Checked, each from its first call on (no warm-up needed):
//  - agent::QLearner::act and ::observe, per step and at the end of each epoch (the least-squares
//    update, rank-deficient and rejected epochs included);
//  - plant::Plant::step, signal excitations (none, Gaussian, multisine), measurement noise,
//    saturation, the reference's initial state;
//  - interval::Propagator::set_model, step, policy_input, project;
//  - safety::Sherpa::observe, filter (every mode), set_model;
//  - sysid::LeastSquaresIdentifier::observe for every window, InstrumentalIdentifier::observe;
//  - the stage runner's step loop with recording, kernel updates (and their closed-loop radius)
//    and episode resets, for every config in configs/ (and msd/safe_curriculum with
//    sysid.estimator: instrumental): from its second step to its last (the
//    window is opened from the progress hook, which runs after a step).
// Not checked: stage set-up, the first step and the metrics after the loop (once per stage).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <limits>
#include <spdlog/spdlog.h>
#include <string>
#include <utility>
#include <vector>

#include "../sysid/sysid_test_util.hpp"
#include "agent/q_learner.hpp"
#include "alloc_guard_impl.hpp"
#include "common/rng.hpp"
#include "config/loader.hpp"
#include "experiment/run.hpp"
#include "interval/propagation.hpp"
#include "linalg/eig.hpp"
#include "linalg/zoh.hpp"
#include "plant/lti.hpp"
#include "plant/mass_spring_damper.hpp"
#include "safety/sherpa.hpp"
#include "signal/excitation.hpp"
#include "signal/reference.hpp"
#include "sysid/instrumental_identifier.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "shipped_configs.hpp"

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "build this test with alloc_guard.hpp force-included"
#endif

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using scl_test::NoAllocation;

namespace {

MatrixXd normal_matrix(scl::Rng& rng, Index rows, Index cols, double std) {
  MatrixXd M(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) M(i, j) = rng.normal(0.0, std);
  return M;
}

/// A rotation by `angle`: a harmonic oscillator (ω = 1) sampled exactly, so r1² + r2² is
/// constant along every trajectory.
MatrixXd rotation(double angle) {
  MatrixXd F(2, 2);
  F << std::cos(angle), std::sin(angle), -std::sin(angle), std::cos(angle);
  return F;
}

}  // namespace

TEST_CASE("the allocation guards are live", "[no_malloc]") {
  static const void* volatile sink = nullptr;
  long eigen = 0, news = 0;
  {
    NoAllocation guard(/*report=*/false);
    VectorXd v(1000);
    sink = v.data();
    std::vector<int> w(1000);
    sink = w.data();
    eigen = guard.eigen();
    news = guard.news();
  }
  CHECK(eigen == 1);
  CHECK(news == 1);
  CHECK(sink != nullptr);
  // Outside a scope nothing is counted.
  const long before = scl_test::eigen_allocations() + scl_test::new_allocations();
  {
    VectorXd v(1000);
    std::vector<int> w(1000);
    sink = v.data();
    sink = w.data();
  }
  CHECK(scl_test::eigen_allocations() + scl_test::new_allocations() == before);
  // The window used by the stage-runner checks.
  scl_test::Window window;
  window.report = false;
  window.open();
  {
    MatrixXd m = MatrixXd::Identity(30, 30) * 2.0;
    sink = m.data();
  }
  window.close();
  CHECK(window.eigen == 1);
  CHECK(window.openings == 1);
}

TEST_CASE("Q-learner: act and observe, per step and per epoch update", "[no_malloc][agent]") {
  // X = [x (4); r (4: two oscillators)], 2 agent inputs: d = 10. Two exact oscillators make
  // the r–r diagonal features dependent, so accepted updates run the rank-deficient branch.
  constexpr Index n = 4, p = 4, nx = n + p, ma = 2;
  scl::Rng rng(5);
  MatrixXd T = MatrixXd::Zero(nx, nx);
  const MatrixXd A = normal_matrix(rng, n, n, 1.0);
  T.topLeftCorner(n, n) = A * (0.9 / A.cwiseAbs().rowwise().sum().maxCoeff());
  T.block(n, n, 2, 2) = rotation(0.01);
  T.block(n + 2, n + 2, 2, 2) = rotation(0.023);
  MatrixXd B = MatrixXd::Zero(nx, ma);
  B.topRows(n) = normal_matrix(rng, n, ma, 1.0);
  const MatrixXd Q1 = MatrixXd::Identity(nx, nx), R = MatrixXd::Identity(ma, ma);

  struct Case {
    scl::agent::Algorithm algorithm;
    bool constant;
    double excitation;
    scl::agent::Estimator estimator{scl::agent::Estimator::kEpoch};
    scl::agent::Instrument instrument{scl::agent::Instrument::kNone};
    int sweeps{1};
    int update_every{0};
  };
  using scl::agent::Algorithm;
  using scl::agent::Estimator;
  using scl::agent::Instrument;
  const Case cases[] = {
      {Algorithm::kValueIteration, false, 1.0},
      {Algorithm::kPolicyIteration, false, 1.0},
      {Algorithm::kValueIteration, true, 1.0},
      {Algorithm::kPolicyIteration, true, 1.0},
      {Algorithm::kValueIteration, false, 0.0},  // no PE: rejected
      // The all-data estimator (always with the constant feature), both instruments, several
      // sweeps per update and updates more often than once per epoch length.
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kLagged, 3, 0},
      {Algorithm::kPolicyIteration, true, 1.0, Estimator::kAllData, Instrument::kLagged, 2, 0},
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kNone, 1, 20},
      {Algorithm::kPolicyIteration, true, 1.0, Estimator::kAllData, Instrument::kNone, 1, 20},
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kLagged2sls, 2, 15},
      {Algorithm::kPolicyIteration, true, 1.0, Estimator::kAllData, Instrument::kLagged2sls, 1, 0},
      // Least squares in square-root form with sweeps: auto (affine sweeps, residual gate) and a
      // stated count.
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kNone, 0, 0},
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kNone, 4, 15},
      {Algorithm::kValueIteration, true, 1.0, Estimator::kAllData, Instrument::kLagged, 5, 0}};
  for (const Case& c : cases) {
    scl::agent::LearnerOptions o;
    o.algorithm = c.algorithm;
    o.constant_feature = c.constant;
    o.sample_factor = 1.5;
    o.estimator = c.estimator;
    o.instrument = c.instrument;
    o.sweeps = c.sweeps;
    o.update_every = c.update_every;
    scl::agent::QLearner learner(o, nx, ma, 0.8, MatrixXd::Identity(nx + ma, nx + ma));
    VectorXd X = VectorXd::Zero(nx), X_next(nx), u(ma), QX(nx), Ru(ma);
    X.head(n) = normal_matrix(rng, n, 1, 1.0);
    X.segment(n, 2) << 1.0, 0.0;
    X.tail(2) << 0.0, 0.5;
    const Index epochs = 6;
    // The noise for every step, drawn beforehand (Rng does not allocate, but this keeps the
    // loop to the code under test).
    const MatrixXd noise = c.excitation * normal_matrix(rng, ma, epochs * learner.epoch_length(), 1.0);
    const Index features = scl::agent::feature_count(nx + ma) + (c.constant ? 1 : 0);
    int attempted = 0, accepted = 0, partial_rank = 0, rejected = 0;
    long eigen = 0, news = 0;
    {
      NoAllocation guard;
      for (Index k = 0; k < noise.cols(); ++k) {
        learner.act(X, u);
        u += noise.col(k);
        X_next.noalias() = T * X;
        X_next.noalias() += B * u;
        QX.noalias() = Q1 * X;
        Ru.noalias() = R * u;
        const double cost = X.dot(QX) + u.dot(Ru);
        const auto outcome = learner.observe(X, u, cost, X_next);
        if (outcome.attempted()) {
          ++attempted;
          accepted += outcome.updated();
          rejected += !outcome.updated();
          partial_rank += outcome.updated() && outcome.rank < features;
        }
        X.swap(X_next);
        if (!X.allFinite() || X.cwiseAbs().maxCoeff() > 1e6) X.head(n).setConstant(0.1);
      }
      eigen = guard.eigen();
      news = guard.news();
    }
    INFO("algorithm " << static_cast<int>(c.algorithm) << ", constant " << c.constant
                      << ", excitation " << c.excitation << ", estimator "
                      << static_cast<int>(c.estimator) << ", instrument "
                      << static_cast<int>(c.instrument));
    CHECK(eigen == 0);
    CHECK(news == 0);
    CHECK(attempted == learner.max_updates(noise.cols()));
    if (c.excitation > 0) {
      CHECK(accepted >= 1);
      CHECK(partial_rank >= 1);  // the rank-deficient branch ran under the guard
    } else {
      CHECK(rejected == epochs);
    }
  }
}

TEST_CASE("plant step, excitation, noise, saturation, reference reset", "[no_malloc][plant][signal]") {
  scl::plant::MsdParams msd;
  msd.masses = {{"m1", 0.3, -1, 6}, {"m2", 0.8, 3, -1}, {"m3", 0.4, 4, 3}};
  const auto model = scl::plant::discretise(scl::plant::mass_spring_damper(msd), 0.01);
  const Index n = model.n(), m = model.m();
  scl::plant::Plant plant(model);
  scl::signal::GaussianExcitation gauss{{0.0}, {1.5}};
  scl::signal::MultisineExcitation multi{{0.5}, 0.1, 5.0, 12};
  std::vector<std::unique_ptr<scl::signal::Excitation>> excitations;
  excitations.push_back(scl::signal::make_excitation(scl::signal::NoExcitation{}, m, 0.01, 1));
  excitations.push_back(scl::signal::make_excitation(gauss, m, 0.01, 2));
  excitations.push_back(scl::signal::make_excitation(multi, m, 0.01, 3));
  scl::signal::MeasurementNoise noise(VectorXd::Constant(n, 0.001), VectorXd::Constant(n, 0.0012), 4);
  scl::signal::Saturation sat{VectorXd::Constant(m, -5.0), VectorXd::Constant(m, 5.0)};
  scl::signal::ReferenceParams rp;
  rp.sinusoids = {{"ref", 0.1, 1.0, -1.0, 1.0}, {"ref2", 0.2, 2.0, 0.5, 0.5}};
  const scl::signal::Reference reference(rp, 0.01);
  scl::Rng rng(6);
  VectorXd x0 = VectorXd::Zero(n), e(m), u(m), y(n), r(reference.p());
  double total = 0.0;
  long eigen = 0, news = 0;
  {
    NoAllocation guard;
    for (int episode = 0; episode < 3; ++episode) {
      x0(0) = 0.1 * episode;
      plant.reset(x0);
      reference.initial_state(rng, r);
      for (int k = 0; k < 500; ++k) {
        u.setZero();
        for (auto& ex : excitations) {
          ex->sample(e);
          u += e;
        }
        sat.apply(u);
        plant.step(u);
        noise.apply(plant.state(), y);
        total += y.sum() + r.sum();
      }
    }
    eigen = guard.eigen();
    news = guard.news();
  }
  CHECK(eigen == 0);
  CHECK(news == 0);
  CHECK(std::isfinite(total));
  CHECK(reference.initial_state(rng).size() == reference.p());
}

TEST_CASE("interval propagation: set_model, step, policy_input, project", "[no_malloc][interval]") {
  scl::Rng rng(17);
  constexpr Index nx = 8, m = 3, horizon = 20;
  const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
  MatrixXd Tc = normal_matrix(rng, nx, nx, 1.0);
  Tc = Tc * (0.9 / Tc.cwiseAbs().rowwise().sum().maxCoeff()) + Bc * K;
  scl::interval::IntervalModel model{Tc, 1e-3 * Tc.cwiseAbs(), Bc, 1e-3 * Bc.cwiseAbs()};
  scl::interval::Propagator prop(nx, m, horizon);
  const VectorXd c = VectorXd::Constant(nx, 0.3), r = VectorXd::Constant(nx, 0.05);
  const double typical = (K * c).cwiseAbs().maxCoeff();
  prop.set_bounds(VectorXd::Constant(m, -0.3 * typical), VectorXd::Constant(m, 0.3 * typical));
  const VectorXd em = VectorXd::Constant(m, 0.01), er = VectorXd::Constant(m, 0.02);
  const MatrixXd K2 = 0.9 * K;
  VectorXd um(m), ur(m), mid(nx), rad(nx);
  int steps = 0;
  double total = 0.0;
  long eigen = 0, news = 0;
  {
    NoAllocation guard;
    for (int rep = 0; rep < 20; ++rep) {
      model.Tr(0, 0) = 1e-3 * rep;  // a new identified model every step, as in the stage runner
      prop.set_model(model);
      prop.policy_input(K, em, er, c, r, um, ur);
      prop.step(c, r, um, ur, mid, rad);
      steps += prop.project(rep % 2 ? K : K2, em, er, mid, rad, horizon,
                            [&](int, const Eigen::Ref<const VectorXd>& cj,
                                const Eigen::Ref<const VectorXd>& rj) {
                              total += cj.sum() + rj.sum();
                              return true;
                            });
    }
    eigen = guard.eigen();
    news = guard.news();
  }
  CHECK(eigen == 0);
  CHECK(news == 0);
  CHECK(steps > 0);
  CHECK(std::isfinite(total));
}

TEST_CASE("SHERPA: observe, filter in every mode, set_model", "[no_malloc][safety]") {
  // The double integrator of tests/safety/sherpa_test.cpp with an adversarial agent.
  constexpr double dt = 0.1;
  scl::interval::IntervalModel model;
  model.Tc = MatrixXd(2, 2);
  model.Tc << 1, dt, 0, 1;
  model.Bc = MatrixXd(2, 1);
  model.Bc << 0.5 * dt * dt, dt;
  model.Tr = MatrixXd::Constant(2, 2, 1e-4);
  model.Br = MatrixXd::Constant(2, 1, 1e-4);
  scl::safety::SherpaParams p;
  p.restricted = {0};
  p.fss_lower = VectorXd::Constant(1, -1.0);
  p.fss_upper = VectorXd::Constant(1, 1.0);
  p.reach = VectorXd::Constant(1, 0.1);
  p.closeness = {0, 1};
  p.delta = VectorXd::Constant(2, 0.05);
  p.h_min = 5;
  p.h_max = 40;
  p.keep_excitation = true;
  p.excitation_mean = VectorXd::Zero(1);
  p.excitation_radius = VectorXd::Constant(1, 0.01);
  p.noise_radius = VectorXd::Constant(2, 1e-4);
  p.u_lower = VectorXd::Constant(1, -1.0);
  p.u_upper = VectorXd::Constant(1, 1.0);
  p.agent_rows = {0};
  MatrixXd K(1, 2);
  K << 2.0, 2.5;
  int modes[5] = {0, 0, 0, 0, 0};
  long eigen = 0, news = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    // Seeds 3 and 4: zonotope projections and the neighbour search of the closeness check.
    p.sets = seed > 2 ? scl::safety::SetRepresentation::kZonotope
                      : scl::safety::SetRepresentation::kInterval;
    p.closeness_neighbours = seed > 2;
    scl::safety::Sherpa filter(p, seed);
    scl::Rng rng(seed);
    VectorXd X = VectorXd::Zero(2), e = VectorXd::Zero(1), u(1), next(2);
    NoAllocation guard;
    for (int k = 0; k < 200; ++k) {  // inactive until the first model
      X(0) = 0.3 * std::sin(0.05 * k);
      X(1) = 0.015 * std::cos(0.05 * k);
      filter.observe(X);
      u(0) = 0.0;
      modes[static_cast<int>(filter.filter(scl::safety::StepInput{X, K, e}, u).mode) + 1]++;
    }
    X.setZero();
    for (int k = 0; k < 1500; ++k) {
      filter.set_model(model);
      filter.observe(X);
      u(0) = rng.uniform() < 0.8 ? 1.0 : rng.uniform(-1.0, 1.0);  // pushes towards the FSS
      e(0) = rng.uniform(-0.01, 0.01);
      const auto d = filter.filter(scl::safety::StepInput{X, K, e}, u);
      modes[static_cast<int>(d.mode) + 1]++;
      next.noalias() = model.Tc * X;
      next.noalias() += model.Bc * u;
      X.swap(next);
    }
    eigen += guard.eigen();
    news += guard.news();
  }
  CHECK(eigen == 0);
  CHECK(news == 0);
  INFO("inactive " << modes[0] << ", approve " << modes[1] << ", suggest " << modes[2]
                   << ", backup " << modes[3] << ", last resort " << modes[4]);
  CHECK(modes[0] > 0);
  CHECK(modes[1] > 0);
  CHECK(modes[2] > 0);
  CHECK(modes[3] > 0);
}

TEST_CASE("identifier: observe() for every window", "[no_malloc][sysid]") {
  namespace t = scl::sysid::test;
  using scl::sysid::Window;
  scl::Rng rng(91);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  const t::Data d = t::simulate(sys, 1600, rng, sim);
  const VectorXd zero_u = VectorXd::Zero(3);
  VectorXd bad = d.X.col(0);
  bad(2) = std::numeric_limits<double>::quiet_NaN();
  for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
    scl::sysid::IdentifierOptions o;
    o.window = w;
    o.window_length = 300;
    o.sample_factor = 1.0;
    scl::sysid::LeastSquaresIdentifier id(o, 6, 3, 2);
    long eigen = 0, news = 0;
    int valid = 0;
    {
      NoAllocation guard;
      for (Index k = 0; k < 1200; ++k)
        valid += id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
      id.observe(bad, d.U.col(0), d.X_next.col(0), d.R.col(0), d.R_next.col(0));  // rejected
      for (Index k = 1200; k < 1600; ++k)  // singular: failed solves
        id.observe(d.X.col(k), zero_u, d.X_next.col(k), d.R.col(k), d.R_next.col(k));
      id.reset();
      eigen = guard.eigen();
      news = guard.news();
    }
    CHECK(eigen == 0);
    CHECK(news == 0);
    CHECK(valid > 0);
    CHECK(id.model().samples == 0);
  }
}

TEST_CASE("instrumental identifier: observe()", "[no_malloc][sysid]") {
  namespace t = scl::sysid::test;
  scl::Rng rng(92);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  const t::Data d = t::simulate(sys, 1600, rng, sim);
  const VectorXd zero_u = VectorXd::Zero(3);
  VectorXd bad = d.X.col(0);
  bad(2) = std::numeric_limits<double>::quiet_NaN();
  scl::sysid::IdentifierOptions o;
  o.estimator = scl::sysid::Estimator::kInstrumental;
  o.sample_factor = 1.0;
  scl::sysid::InstrumentalIdentifier id(o, 6, 3, 2, 3);
  long eigen = 0, news = 0;
  int valid = 0;
  {
    NoAllocation guard;
    // Open loop: the input itself is exogenous.
    for (Index k = 0; k < 1200; ++k)
      valid += id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k),
                          d.U.col(k));
    id.observe(bad, d.U.col(0), d.X_next.col(0), d.R.col(0), d.R_next.col(0), d.U.col(0));
    for (Index k = 1200; k < 1600; ++k)  // singular: failed solves
      id.observe(d.X.col(k), zero_u, d.X_next.col(k), d.R.col(k), d.R_next.col(k), zero_u);
    id.reset();
    eigen = guard.eigen();
    news = guard.news();
  }
  CHECK(eigen == 0);
  CHECK(news == 0);
  CHECK(valid > 0);
  CHECK(id.failed_solves() == 0);  // reset
  CHECK(id.model().samples == 0);
}

TEST_CASE("stage runner: the step loop with recording, for every config", "[no_malloc][experiment]") {
  namespace fs = std::filesystem;
  const std::vector<fs::path> configs = scl_test::shipped_configs();
  REQUIRE(configs.size() >= 9);
  // The production logger path: debug messages (rejected epochs) are filtered, not formatted.
  spdlog::default_logger_raw()->set_level(spdlog::level::warn);
  // Every config as shipped, and the MSD safe curriculum with the instrumental identifier.
  // Last, the MSD safe curriculum with the per-part profile on (scl bench --profile: the stage
  // runner's timed loop and the filter's and handoff's timers).
  struct Case {
    fs::path file;
    std::vector<std::string> sets;
    bool profiled;
  };
  std::vector<Case> cases;
  for (const fs::path& file : configs) cases.push_back({file, {}, false});
  cases.push_back({fs::path(SCL_SOURCE_DIR) / "configs/msd/safe_curriculum.yaml",
                   {"defaults.sysid.estimator=instrumental"}, false});
  cases.push_back({fs::path(SCL_SOURCE_DIR) / "configs/msd/safe_curriculum.yaml", {}, true});
  // The model-based learner (its Riccati solve allocates and is bracketed by model_solve), with
  // and without SHERPA; the all-data least squares with sweeps: auto on a noise-free config.
  cases.push_back({fs::path(SCL_SOURCE_DIR) / "configs/msd/safe_curriculum.yaml",
                   {"defaults.agent.algorithm=model_based"}, false});
  cases.push_back({fs::path(SCL_SOURCE_DIR) / "configs/msd/curriculum_noise.yaml",
                   {"defaults.agent.algorithm=model_based"}, false});
  cases.push_back({fs::path(SCL_SOURCE_DIR) / "configs/msd/curriculum.yaml",
                   {"defaults.agent.estimator=all_data"}, false});
  // Every record level: the decimated and summary recorders skip rows, never allocate them.
  scl::experiment::RecordSpec decimated, summary;
  decimated.level = scl::experiment::RecordLevel::kDecimated;
  decimated.every = 7;
  summary.level = scl::experiment::RecordLevel::kSummary;
  const scl::experiment::RecordSpec levels[] = {scl::experiment::RecordSpec{}, decimated, summary};
  for (const scl::experiment::RecordSpec& level : levels)
  for (const auto& [file, sets, profiled] : cases) {
    scl::experiment::RunSpec spec = scl::config::load_file(file.string(), sets);
    // Short stages keep the test fast (also under the sanitizers), long enough for several
    // kernel updates, the first identified model and the safety filter's decisions.
    for (auto& s : spec.stages) {
      s.duration = std::min(s.duration, 12.0);
      s.record = level;
    }
    scl_test::Window window;
    std::int64_t guarded_steps = 0, expected_steps = 0;
    int ended_open = 0;
    scl::experiment::RunOptions opts;
    opts.log = spdlog::default_logger_raw();
    opts.progress_every = 1;
    // Called after every step: the window opens after the first step of a stage and closes
    // after its last, so every later step (with its kernel updates and episode resets) runs
    // under the guard; stage set-up, the first step and the metrics after the loop do not.
    opts.progress = [&](int, std::int64_t done, std::int64_t total) {
      if (window.is_open()) ++guarded_steps;  // step `done` ran inside the window
      if (done == 1) window.open();
      if (done == total) window.close();
    };
    // The periodic model-based backup solve (a DARE every model_backup_every steps) allocates
    // and is left out: the window closes around it, exactly.
    int model_solves = 0;
    bool closed_for_solve = false;
    opts.model_solve = [&](bool begin) {
      if (begin && window.is_open()) {
        window.close();
        closed_for_solve = true;
        ++model_solves;
      } else if (!begin && closed_for_solve) {
        window.open();
        closed_for_solve = false;
      }
    };
    opts.on_stage = [&](int, const scl::experiment::StageRecord& rec) {
      // A stage that diverged (e.g. value iteration on the quadrotor) ends its loop at the
      // diverging step, before that step's progress call: the window is still open, and the
      // last step was not counted. Any other stage must have closed it.
      if (window.is_open()) {
        window.close();
        if (!rec.metrics.diverged) ++ended_open;
      }
      expected_steps += rec.steps - (rec.metrics.diverged ? 2 : 1);
    };
    scl::experiment::StageProfile profile;
    if (profiled) opts.profile = &profile;
    const scl::experiment::RunRecord record = scl::experiment::run(spec, "test", opts);
    INFO(file.string() << (sets.empty() ? "" : " --set " + sets.front()) << " record "
                       << scl::experiment::to_string(level.level)
                       << (profiled ? " (profiled)" : ""));
    if (profiled) {
      CHECK(profile.steps > 0);
      CHECK(profile.filter.projections > 0);
      CHECK(profile.handoffs > 0);
    }
    CHECK(window.eigen == 0);
    CHECK(window.news == 0);
    CHECK(ended_open == 0);
    CHECK(window.openings == static_cast<long>(spec.stages.size()) + model_solves);
    bool model_backup = false;
    for (const auto& s : spec.stages)
      if (const auto* sh = std::get_if<scl::experiment::SherpaSpec>(&s.safety)) model_backup = model_backup || sh->model_backup;
    bool model_based = false;
    for (const auto& s : spec.stages)
      model_based = model_based || s.learner.algorithm == scl::agent::Algorithm::kModelBased;
    // The exception is used exactly where it exists.
    CHECK((model_solves > 0) == (model_backup || model_based));
    CHECK(guarded_steps == expected_steps);
    std::int64_t updates = 0;
    for (const auto& s : record.stages)
      updates += static_cast<std::int64_t>(s.updates.size() + s.history.t.size());  // summary: history
    CHECK(updates > 0);
  }
}

namespace {

/// A RecordSink that only counts: what the Recorder hands over when a block is full must not
/// allocate on the Recorder's side (io::ResultStream's HDF5 calls allocate inside libhdf5; its
/// own buffers are sized at the stage's start).
class CountingSink final : public scl::experiment::RecordSink {
 public:
  void begin_stage(int, const scl::experiment::StageRecord&, const scl::experiment::StreamExpectation&) override {}
  void steps(const scl::experiment::StageRecord& b, std::int64_t count) override {
    step_rows += count;
    ++step_blocks;
    last_t = b.t(count - 1);
  }
  void identifications(const scl::experiment::StageRecord&, std::int64_t count) override {
    sysid_rows += count;
    ++sysid_blocks;
  }
  void updates(const scl::experiment::StageRecord&, std::size_t count) override {
    update_rows += static_cast<std::int64_t>(count);
    ++update_blocks;
  }
  void end_stage(int, const scl::experiment::StageRecord&) override {}
  std::int64_t step_rows{0}, sysid_rows{0}, update_rows{0};
  int step_blocks{0}, sysid_blocks{0}, update_blocks{0};
  double last_t{0.0};
};

}  // namespace

TEST_CASE("stage runner streaming to a sink: blocks handed over without allocating",
          "[no_malloc][experiment]") {
  spdlog::default_logger_raw()->set_level(spdlog::level::warn);
  scl::experiment::RecordSpec decimated;
  decimated.level = scl::experiment::RecordLevel::kDecimated;
  decimated.every = 3;
  for (const scl::experiment::RecordSpec& level : {scl::experiment::RecordSpec{}, decimated}) {
    // 40 000 steps, an identification row a step, ~530 kernel updates: several blocks of each.
    scl::experiment::RunSpec spec = scl::config::load_file(
        std::string(SCL_SOURCE_DIR) + "/configs/msd/one_mass.yaml",
        {"stages[0].duration=400", "stages[0].sysid.enabled=true", "stages[0].sysid.record_every=1"});
    spec.stages[0].record = level;
    CountingSink sink;
    scl_test::Window window;
    scl::experiment::RunOptions opts;
    opts.sink = &sink;
    opts.progress_every = 1;
    opts.progress = [&](int, std::int64_t done, std::int64_t total) {
      if (done == 1) window.open();
      if (done == total) window.close();
    };
    opts.model_solve = [&](bool begin) {
      if (begin && window.is_open()) window.close();
    };
    const scl::experiment::RunRecord record = scl::experiment::run(spec, "test", opts);
    INFO(scl::experiment::to_string(level.level));
    CHECK(window.eigen == 0);
    CHECK(window.news == 0);
    REQUIRE(record.stages.size() == 1);
    CHECK(record.stages[0].streamed);
    CHECK(sink.step_rows == level.rows(40000));
    const bool full = level.level == scl::experiment::RecordLevel::kFull;  // decimated: one block
    CHECK(sink.step_blocks >= (full ? 3 : 1));
    CHECK(sink.sysid_blocks >= (full ? 3 : 1));
    CHECK(sink.update_blocks >= 2);
    CHECK(sink.last_t > 399.0);
  }
}
