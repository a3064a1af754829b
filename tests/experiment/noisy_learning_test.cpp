// Learning under measurement noise on plants nobody tuned for (issue 16): seeded random
// open-loop-unstable LTI plants, σ = 1e-3 on every measured state, the all-data estimator.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "common/rng.hpp"
#include "experiment/generated_plants.hpp"
#include "experiment/stage_runner.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {
using scl_test::Generated;
using scl_test::generate;

// Data budget: 20 offline episodes of 3 s at dt = 0.02 s (3000 transitions), x0 uniform in
// [−1, 1] per state, excitation N(0, 1) on every input. Q = I, R = I, γ = 0.995 (a 4 s
// horizon). VI from H0 = I (K0 = 0, the open loop): the first update after 20 (d(d+1)/2 + 1)
// transitions, then one per episode, each 100 sweeps on all the data so far. Measured with
// other schedules (same plants): an update every 3 (d(d+1)/2 + 1) transitions with 100 sweeps,
// plants 0, 2 and 3 diverge (early estimates from few data drive the unstable plant away); with
// one sweep per update 14 of 20 stabilise, median gain error 0.56 (VI is far from converged).
StageSpec noisy_stage(const Generated& g) {
  StageSpec s = scl_test::generated_stage(g, "generated", 1.0);
  s.dt = 0.02;
  s.duration = 3.0;
  s.episodes = 20;
  s.task.discount = 0.995;
  s.learner.algorithm = agent::Algorithm::kValueIteration;
  s.learner.estimator = agent::Estimator::kAllData;
  s.learner.sample_factor = 20;  // the first update after 20 (d(d+1)/2 + 1) transitions
  s.learner.update_every = 150;  // then one per episode
  s.learner.sweeps = 100;
  s.excitation = signal::GaussianExcitation{{0.0}, {1.0}};
  s.noise.std = {1e-3};
  s.initial_state = {{{"*"}, -1.0, 1.0}};
  return s;
}
}  // namespace

TEST_CASE("20 generated unstable plants with measurement noise: K* learned from 60 s of data",
          "[experiment][noise]") {
  Rng rng(20261217);
  int stabilising = 0;
  std::vector<double> errors;
  for (int plant = 0; plant < 20; ++plant) {
    const Generated g = generate(rng);
    StageContext ctx;
    ctx.seed = 1000 + static_cast<std::uint64_t>(plant);
    const StageRecord rec = run_stage(noisy_stage(g), ctx);
    INFO("plant " << plant << ": n " << g.A.rows() << ", m " << g.B.cols() << ", rightmost "
                  << g.rightmost << "/s, gain error " << rec.metrics.gain_error << ", "
                  << rec.metrics.note);
    REQUIRE(rec.metrics.optimum_ok);
    CHECK_FALSE(rec.metrics.diverged);
    stabilising += rec.metrics.stabilising;
    errors.push_back(rec.metrics.gain_error);
  }
  std::sort(errors.begin(), errors.end());
  const double median = 0.5 * (errors[9] + errors[10]);
  INFO("stabilising " << stabilising << "/20, median gain error " << median << ", worst "
                      << errors.back());
  CHECK(stabilising >= 19);  // >= 95 %
  CHECK(median <= 5e-2);
}
