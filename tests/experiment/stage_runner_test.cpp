#include "experiment/stage_runner.hpp"

#include <catch2/catch.hpp>
#include <cmath>

#include "experiment/run.hpp"
#include "experiment/stages.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {
// SPEC §4: noise-free data with PE reproduce model-based VI, which converges to K*; issue 2
// requires 1e-3 relative after 50 s.
constexpr double kConvergedGainError = 1e-3;

StageSpec one_mass_stage(agent::Algorithm alg) {
  StageSpec s = scl_test::one_mass_stage();
  s.duration = 50;
  s.learner.algorithm = alg;
  return s;
}

StageSpec three_mass_stage() {
  StageSpec s = one_mass_stage(agent::Algorithm::kValueIteration);
  plant::MsdParams msd;
  msd.masses = {{"m1", 0.3, -1, 6}, {"m2", 0.8, 3, -1}, {"m3", 0.4, 4, 3}};
  s.plant = msd;
  s.task.errors = {{"m1.x", "", 1e5}, {"m2.x", "", 1e5}, {"m3.x", "ref", 1e5}};
  s.task.agent_inputs = {"m1.f", "m2.f", "m3.f"};
  return s;
}

StageContext context(std::uint64_t seed) {
  StageContext c;
  c.seed = seed;
  return c;
}
}  // namespace

TEST_CASE("noise-free one-mass stage: learned K reaches K* (VI and PI)", "[experiment]") {
  for (const auto alg : {agent::Algorithm::kValueIteration, agent::Algorithm::kPolicyIteration}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      const StageRecord rec = run_stage(one_mass_stage(alg), context(seed));
      INFO("algorithm " << static_cast<int>(alg) << " seed " << seed);
      REQUIRE(rec.metrics.optimum_ok);
      CHECK(rec.metrics.gain_error <= kConvergedGainError);
      CHECK(rec.metrics.stabilising);
      CHECK(rec.metrics.updates_accepted > 10);
      CHECK(rec.steps == 5000);
      CHECK(rec.x.allFinite());
    }
  }
}

TEST_CASE("same spec and seed give identical records; another seed differs", "[experiment]") {
  const StageSpec s = three_mass_stage();
  const StageRecord a = run_stage(s, context(7));
  const StageRecord b = run_stage(s, context(7));
  const StageRecord c = run_stage(s, context(8));
  CHECK(a.x == b.x);
  CHECK(a.u == b.u);
  CHECK(a.cost == b.cost);
  REQUIRE(a.updates.size() == b.updates.size());
  for (std::size_t i = 0; i < a.updates.size(); ++i) CHECK(a.updates[i].H == b.updates[i].H);
  CHECK_FALSE(a.x == c.x);
}

TEST_CASE("zero excitation: epochs rejected, no NaN, no crash", "[experiment]") {
  StageSpec s = one_mass_stage(agent::Algorithm::kValueIteration);
  s.excitation = signal::NoExcitation{};
  s.initial_state.clear();
  s.reference.sinusoids = {{"ref", 0.0, 1.0, 0.0, 0.0}};
  const StageRecord rec = run_stage(s, context(1));
  CHECK(rec.x.allFinite());
  CHECK(rec.metrics.updates_accepted == 0);
  CHECK(rec.metrics.updates_rejected > 0);
  CHECK(std::isfinite(rec.metrics.gain_error));
}

TEST_CASE("offline episodes reset the plant and keep learning", "[experiment]") {
  StageSpec s = three_mass_stage();
  s.duration = 10;
  s.episodes = 3;
  const StageRecord rec = run_stage(s, context(3));
  CHECK(rec.steps == 3000);
  CHECK(rec.episode(0) == 0);
  CHECK(rec.episode(2999) == 2);
  CHECK(rec.t(1000) == 0.0);  // time restarts each episode
  CHECK(rec.x.row(1000) != rec.x.row(999));
}

TEST_CASE("a diverging stage ends early and is reported", "[experiment]") {
  StageSpec s = three_mass_stage();
  s.excitation = signal::NoExcitation{};
  s.initial_kernel = NewEntries::kZero;  // K = 0: the open loop of the unstable 3-MSD
  s.bounds = {};
  s.duration = 2000;
  const StageRecord rec = run_stage(s, context(1));
  CHECK(rec.metrics.diverged);
  CHECK(rec.steps < 200000);
  CHECK_FALSE(rec.metrics.note.empty());
}

TEST_CASE("an interrupted run is marked incomplete", "[experiment]") {
  RunSpec spec;
  spec.stages = {three_mass_stage(), three_mass_stage()};
  std::atomic<bool> stop{true};
  RunOptions opt;
  opt.stop = &stop;
  const RunRecord rec = run(spec, "test", opt);
  CHECK_FALSE(rec.complete);
  CHECK(rec.stages.size() == 1);
  CHECK(rec.stages[0].steps == 0);
}
