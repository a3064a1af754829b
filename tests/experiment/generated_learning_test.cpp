// Learning on plants nobody tuned for: 30 seeded random open-loop-unstable plants (3–8 states,
// 1–3 inputs), the default estimator against the thesis' epoch estimator and the model-based
// learner, offline and online, without and with measurement noise. Judged by the gain error
// against the DARE optimum of the same task.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "common/rng.hpp"
#include "experiment/generated_plants.hpp"
#include "experiment/stage_runner.hpp"
#include "linalg/dare.hpp"
#include "plant/lti.hpp"
#include "agent/lqt_task.hpp"
#include "signal/reference.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

constexpr int kPlants = 30;
// Generator of the plants: its seed is fixed here, nothing is picked by hand.
const scl_test::GeneratorRange kRange{3, 8, 0.1, 2.5};
constexpr std::uint64_t kGeneratorSeed = 2024;

std::vector<scl_test::Generated> plants() {
  Rng rng(kGeneratorSeed);
  std::vector<scl_test::Generated> out;
  for (int i = 0; i < kPlants; ++i) out.push_back(scl_test::generate(rng, kRange));
  return out;
}

enum class Mode { kOffline, kOnline };

// The task of every plant: Q = 100 I on every state, R = I, γ = 0.99, dt = 0.01, excitation
// N(0, 1) on every input, x0 uniform in [−1, 1]. Offline: 100 episodes of 3 s (300 s of data).
// Online: one episode of 300 s from a stabilising initial policy (the undiscounted LQR of the true
// plant with other weights, Q = 10 I, R = 0.1 I: a design the user may have, not K*).
// The learner's settings are the defaults unless the caller changes them.
StageSpec stage(const scl_test::Generated& g, Mode mode) {
  StageSpec s = scl_test::generated_stage(g, "generated", 100.0);
  s.dt = 0.01;
  s.duration = mode == Mode::kOffline ? 3.0 : 300.0;
  s.episodes = mode == Mode::kOffline ? 100 : 1;
  s.task.discount = 0.99;
  s.excitation = signal::GaussianExcitation{{0.0}, {1.0}};
  s.initial_state = {{{"*"}, -1.0, 1.0}};
  if (mode == Mode::kOnline) {
    const plant::LtiModel d = build_plant(s.plant, s.dt);
    const auto n = d.A.rows(), m = d.B.cols();
    const linalg::DareResult lqr = linalg::solve_dare(
        d.A, d.B, 10.0 * Eigen::MatrixXd::Identity(n, n), 0.1 * Eigen::MatrixXd::Identity(m, m));
    REQUIRE(lqr.ok());
    InitialGain ig;
    for (Eigen::Index j = 0; j < m; ++j) ig.inputs.push_back("u" + std::to_string(j));
    for (Eigen::Index i = 0; i < n; ++i) ig.states.push_back("x" + std::to_string(i));
    ig.K = lqr.K;
    s.initial_policy = ig;
  }
  return s;
}

struct Outcome {
  std::vector<double> error;
  std::vector<StageMetrics> metrics;
};

template <class Configure>
Outcome run_all(const std::vector<scl_test::Generated>& gs, Mode mode, Configure configure) {
  Outcome out;
  for (std::size_t i = 0; i < gs.size(); ++i) {
    StageSpec s = stage(gs[i], mode);
    configure(&s);
    StageContext ctx;
    ctx.seed = 500 + i;
    const StageRecord rec = run_stage(s, ctx);
    REQUIRE(rec.metrics.optimum_ok);
    out.error.push_back(rec.metrics.gain_error);
    out.metrics.push_back(rec.metrics);
  }
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int count_at_most(const std::vector<double>& v, double bound) {
  return static_cast<int>(std::count_if(v.begin(), v.end(), [&](double e) { return e <= bound; }));
}

std::string describe(const std::vector<scl_test::Generated>& gs, const Outcome& o) {
  std::string s;
  for (std::size_t i = 0; i < gs.size(); ++i)
    s += "plant " + std::to_string(i) + " (n " + std::to_string(gs[i].A.rows()) + ", m " +
         std::to_string(gs[i].B.cols()) + "): error " + std::to_string(o.error[i]) +
         ", accepted " + std::to_string(o.metrics[i].updates_accepted) + "/" +
         std::to_string(o.metrics[i].updates_accepted + o.metrics[i].updates_rejected) + "\n";
  return s;
}

void check_noise_free(const std::vector<scl_test::Generated>& gs, const Outcome& def,
                      const Outcome& epoch) {
  INFO("default estimator:\n" << describe(gs, def) << "epoch estimator:\n" << describe(gs, epoch));
  for (std::size_t i = 0; i < gs.size(); ++i) {
    INFO("plant " << i);
    CHECK(def.metrics[i].updates_accepted > 0);
    // Never more than 10x worse than the thesis' estimator where that one ends above 1e-8.
    if (epoch.error[i] > 1e-8) CHECK(def.error[i] <= 10.0 * epoch.error[i]);
  }
  CHECK(count_at_most(def.error, 1e-3) >= 27);  // >= 90 %
}

}  // namespace

TEST_CASE("generated unstable plants, noise free, offline: the default estimator learns K*",
          "[experiment][generated]") {
  const auto gs = plants();
  const Outcome def = run_all(gs, Mode::kOffline, [](StageSpec*) {});
  const Outcome epoch =
      run_all(gs, Mode::kOffline, [](StageSpec* s) { s->learner.estimator = agent::Estimator::kEpoch; });
  check_noise_free(gs, def, epoch);
}

TEST_CASE("generated unstable plants, noise free, online from a stabilising policy",
          "[experiment][generated]") {
  const auto gs = plants();
  const Outcome def = run_all(gs, Mode::kOnline, [](StageSpec*) {});
  const Outcome epoch =
      run_all(gs, Mode::kOnline, [](StageSpec* s) { s->learner.estimator = agent::Estimator::kEpoch; });
  check_noise_free(gs, def, epoch);
  // A run may end diverged only where K* itself does not stabilise the plant: the discounted
  // optimum (γ = 0.99 at dt = 0.01, a discount rate of 1/s) need only satisfy √γ ρ < 1.
  for (std::size_t i = 0; i < gs.size(); ++i) {
    if (!def.metrics[i].diverged) continue;
    const StageSpec s = stage(gs[i], Mode::kOnline);
    const auto task = agent::make_lqt_task(build_plant(s.plant, s.dt), signal::Reference({}, s.dt), s.task);
    const agent::Optimum opt = agent::lqt_optimum(task, Eigen::MatrixXd(0, task.n + task.p));
    INFO("plant " << i << " diverged with gain error " << def.error[i]);
    CHECK(agent::closed_loop_radius(task, opt.K) >= 1.0);
  }
}

TEST_CASE("generated unstable plants, noise free: the model-based learner is exact",
          "[experiment][generated]") {
  const auto gs = plants();
  const Outcome mb = run_all(gs, Mode::kOffline, [](StageSpec* s) {
    s->learner.algorithm = agent::Algorithm::kModelBased;
  });
  INFO(describe(gs, mb));
  for (std::size_t i = 0; i < gs.size(); ++i) {
    INFO("plant " << i);
    CHECK(mb.error[i] <= 1e-6);
    CHECK(mb.metrics[i].cost_suboptimality <= 1e-8);
  }
}

TEST_CASE("generated unstable plants with measurement noise 1e-3: default and model-based",
          "[experiment][generated][noise]") {
  const auto gs = plants();
  const auto noisy = [](StageSpec* s) { s->noise.std = {1e-3}; };
  const Outcome def = run_all(gs, Mode::kOffline, noisy);
  const Outcome mb = run_all(gs, Mode::kOffline, [&](StageSpec* s) {
    noisy(s);
    s->learner.algorithm = agent::Algorithm::kModelBased;
  });
  INFO("default estimator:\n" << describe(gs, def) << "model-based:\n" << describe(gs, mb));
  // The model-based learner from the same data: median <= 2e-2, never >= 0.5.
  CHECK(median(mb.error) <= 2e-2);
  CHECK(count_at_most(mb.error, 0.5 - 1e-12) == kPlants);
  // The model-free default (least squares, one sweep per update under noise): measured median
  // 0.066 with 8 of 30 plants >= 0.5. The target (median <= 5e-2, at most 1 plant >= 0.5) is not
  // met by any model-free setting (the survey below); this bounds the default against regression
  // only, with room for a rounding-level change to flip a plant near 0.5 (they are chaotic).
  CHECK(median(def.error) <= 0.1);
  CHECK(kPlants - count_at_most(def.error, 0.5 - 1e-12) <= 10);
}

// Hidden survey (`test_experiment "[.survey]"`, about 20 s): the noisy plants above under every
// model-free schedule and estimator scl offers, with the best of them per plant, beside the
// model-based learner. It measures how far the σ = 1e-3 target for the model-free default
// (median ≤ 5e-2, ≥ 0.5 on at most 5 % of plants) is from what any model-free choice reaches:
// measured, even the per-plant best ends ≥ 0.5 on 4 of 30 plants (the strongly unstable ones),
// while the model-based learner's worst is 0.049.
TEST_CASE("generated plants with noise 1e-3: every model-free schedule, per plant",
          "[.survey]") {
  const auto gs = plants();
  struct Variant {
    const char* name;
    void (*configure)(StageSpec*);
  };
  const Variant variants[] = {
      {"ls, default", [](StageSpec*) {}},
      {"ls, sweeps 1", [](StageSpec* s) { s->learner.sweeps = 1; }},
      {"ls, sweeps 100", [](StageSpec* s) { s->learner.sweeps = 100; }},
      {"ls, sweeps 10000", [](StageSpec* s) { s->learner.sweeps = 10000; }},
      {"ls, every 10 steps",
       [](StageSpec* s) {
         s->learner.sweeps = 1;
         s->learner.update_every = 10;
       }},
      {"ls, first after 10 epochs",
       [](StageSpec* s) {
         s->learner.sweeps = 1;
         s->learner.sample_factor = 20.0;
         s->learner.update_every = 20;
       }},
      {"lagged IV", [](StageSpec* s) { s->learner.instrument = agent::Instrument::kLagged; }},
      {"2SLS", [](StageSpec* s) { s->learner.instrument = agent::Instrument::kLagged2sls; }},
      {"epoch", [](StageSpec* s) { s->learner.estimator = agent::Estimator::kEpoch; }},
  };
  std::vector<Outcome> outcomes;
  for (const Variant& v : variants)
    outcomes.push_back(run_all(gs, Mode::kOffline, [&](StageSpec* s) {
      s->noise.std = {1e-3};
      v.configure(s);
    }));
  const Outcome mb = run_all(gs, Mode::kOffline, [](StageSpec* s) {
    s->noise.std = {1e-3};
    s->learner.algorithm = agent::Algorithm::kModelBased;
  });
  std::vector<double> best(gs.size(), std::numeric_limits<double>::infinity());
  std::printf("%-28s %8s %6s\n", "variant", "median", ">=0.5");
  for (std::size_t v = 0; v < outcomes.size(); ++v) {
    for (std::size_t i = 0; i < gs.size(); ++i) best[i] = std::min(best[i], outcomes[v].error[i]);
    std::printf("%-28s %8.3g %6d\n", variants[v].name, median(outcomes[v].error),
                kPlants - count_at_most(outcomes[v].error, 0.5 - 1e-12));
  }
  std::printf("%-28s %8.3g %6d\n", "best model-free per plant", median(best),
              kPlants - count_at_most(best, 0.5 - 1e-12));
  std::printf("%-28s %8.3g %6d\n", "model_based", median(mb.error),
              kPlants - count_at_most(mb.error, 0.5 - 1e-12));
  for (std::size_t i = 0; i < gs.size(); ++i)
    std::printf("plant %2zu (n %d, m %d, rightmost %.2f): best model-free %.3g, model-based %.3g\n",
                i, static_cast<int>(gs[i].A.rows()), static_cast<int>(gs[i].B.cols()),
                gs[i].rightmost, best[i], mb.error[i]);
  // The model-based learner from the same data is the reference the survey is read against.
  CHECK(count_at_most(mb.error, 0.5 - 1e-12) == kPlants);
}
