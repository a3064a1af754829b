#include "experiment/model_handoff.hpp"

#include <catch2/catch.hpp>

#include "common/rng.hpp"
#include "experiment/environment.hpp"
#include "experiment/learning_agent.hpp"
#include "experiment/stages.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

// Noise-free data: least squares recovers the model to rounding, and the certainty-equivalent
// DARE then reproduces the true optimum to the DARE's accuracy.
constexpr double kModelTolerance = 1e-8;
constexpr double kGainTolerance = 1e-6;

// Records what the hand-off gives it.
class RecordingFilter final : public safety::SafetyFilter {
 public:
  void observe(const Eigen::Ref<const Eigen::VectorXd>&) override {}
  safety::Decision filter(const safety::StepInput&, Eigen::Ref<Eigen::VectorXd>) override {
    return {};
  }
  void set_model(const interval::IntervalModel& model) override {
    model_ = model;
    ++models;
  }
  void set_model_gain(const Eigen::Ref<const Eigen::MatrixXd>& K) override {
    gain = K;
    ++gains;
  }
  void clear_model_gain() override { ++clears; }
  interval::IntervalModel model_;
  Eigen::MatrixXd gain;
  int models{0}, gains{0}, clears{0};
};

StageSpec identified_stage(bool model_backup) {
  StageSpec spec = scl_test::one_mass_stage();
  SherpaSpec sherpa;
  sherpa.restricted = {"m3.x"};
  sherpa.model_backup = model_backup;
  sherpa.model_backup_every = 50;
  spec.safety = sherpa;
  return spec;
}

// Drives the true plant with random inputs through the hand-off; returns the new models seen.
int drive(Environment& env, ModelHandoff& handoff, int steps, std::int64_t* first_model_step) {
  Rng rng(11);
  const Eigen::Index nx = env.x().size() + env.reference().p();
  Eigen::VectorXd y(nx), y_next(nx), u(1);
  env.reset(y);
  int new_models = 0;
  for (int k = 0; k < steps; ++k) {
    u(0) = rng.uniform(-2.0, 2.0);
    env.step(u, y_next);
    const ModelHandoff::Step s = handoff.observe(y, u, y_next, k);
    if (s.new_model && new_models++ == 0) *first_model_step = k;
    CHECK((!s.new_model || s.valid));
    y.swap(y_next);
  }
  return new_models;
}

// As drive(), passing the input as the excitation (open loop: all of it is exogenous), or not.
void drive_instrumental(Environment& env, ModelHandoff& handoff, int steps, bool excitation) {
  Rng rng(11);
  const Eigen::Index nx = env.x().size() + env.reference().p();
  Eigen::VectorXd y(nx), y_next(nx), u(1);
  env.reset(y);
  for (int k = 0; k < steps; ++k) {
    u(0) = rng.uniform(-2.0, 2.0);
    env.step(u, y_next);
    if (excitation) {
      handoff.observe(y, u, y_next, u, k);
    } else {
      handoff.observe(y, u, y_next, k);
    }
    y.swap(y_next);
  }
}

}  // namespace

TEST_CASE("identifier hand-off: a known model becomes the filter's interval model",
          "[experiment]") {
  const StageSpec spec = identified_stage(false);
  Environment env(spec, 1, 0);
  LearningAgent agent(spec, env, nullptr, 1, 0);
  RecordingFilter filter;
  ModelHandoff handoff(spec, agent.task(), agent.supervisor_K(), filter);
  REQUIRE(handoff.enabled());
  CHECK(handoff.parameter_names().size() == 4 + 2 + 4);  // A 2x2, B 2x1, F 2x2
  CHECK(handoff.parameter_names().front() == "A[0,0]");
  std::int64_t first = -1;
  const int new_models = drive(env, handoff, 400, &first);
  CHECK(new_models == filter.models);
  CHECK(new_models > 1);
  CHECK(first > 0);
  CHECK(filter.gains == 0);  // no model_backup: no gain offered
  CHECK(filter.clears == 0);
  const interval::IntervalModel& im = filter.model_;
  const Eigen::Index n = 2, p = 2;
  CHECK((im.Tc.topLeftCorner(n, n) - env.model().A).cwiseAbs().maxCoeff() < kModelTolerance);
  CHECK((im.Tc.bottomRightCorner(p, p) - env.reference().F()).cwiseAbs().maxCoeff() <
        kModelTolerance);
  CHECK(im.Tc.topRightCorner(n, p).isZero(0.0));  // the reference does not see the plant
  CHECK(im.Tc.bottomLeftCorner(p, n).isZero(0.0));
  CHECK((im.Bc.topRows(n) - env.model().B).cwiseAbs().maxCoeff() < kModelTolerance);
  CHECK(im.Bc.bottomRows(p).isZero(0.0));
  CHECK(im.Tr.minCoeff() >= 0.0);
  CHECK(im.Tr.maxCoeff() < kModelTolerance);
  CHECK(handoff.interval_model().Tc == im.Tc);
}

TEST_CASE("identifier hand-off: model_backup offers the certainty-equivalent gain",
          "[experiment]") {
  const StageSpec spec = identified_stage(true);
  Environment env(spec, 1, 0);
  LearningAgent agent(spec, env, nullptr, 1, 0);
  RecordingFilter filter;
  int solves = 0, open = 0;
  ModelHandoff handoff(spec, agent.task(), agent.supervisor_K(), filter, [&](bool begin) {
    open += begin ? 1 : -1;
    solves += begin ? 1 : 0;
  });
  std::int64_t first = -1;
  const int new_models = drive(env, handoff, 400, &first);
  CHECK(open == 0);
  CHECK(solves == filter.gains + filter.clears);
  CHECK(solves < new_models);  // at most one solve every model_backup_every steps
  CHECK(solves >= (400 - first) / 50);
  REQUIRE(filter.gains > 0);
  REQUIRE(agent.optimum().ok());
  const Eigen::MatrixXd K_star =
      agent::full_gain(agent.task(), agent.optimum().K, agent.supervisor_K());
  CHECK((filter.gain - K_star).norm() / K_star.norm() < kGainTolerance);
}

TEST_CASE("identifier hand-off: off without a filter or sysid.enabled", "[experiment]") {
  const StageSpec spec = scl_test::one_mass_stage();
  Environment env(spec, 1, 0);
  LearningAgent agent(spec, env, nullptr, 1, 0);
  RecordingFilter filter;
  ModelHandoff off(spec, agent.task(), agent.supervisor_K(), filter);
  CHECK_FALSE(off.enabled());
  CHECK(off.parameter_names().empty());
  StageSpec sysid = spec;
  sysid.sysid.enabled = true;
  ModelHandoff on(sysid, agent.task(), agent.supervisor_K(), filter);
  CHECK(on.enabled());
}

TEST_CASE("identifier hand-off: the instrumental estimator gets the excitation as an instrument",
          "[experiment]") {
  StageSpec spec = identified_stage(false);
  spec.sysid.options.estimator = sysid::Estimator::kInstrumental;
  const Eigen::Index n = 2;
  {  // Noise-free: exact.
    Environment env(spec, 1, 0);
    LearningAgent agent(spec, env, nullptr, 1, 0);
    RecordingFilter filter;
    ModelHandoff handoff(spec, agent.task(), agent.supervisor_K(), filter);
    drive_instrumental(env, handoff, 400, true);
    const interval::IntervalModel& im = filter.model_;
    REQUIRE(filter.models > 1);
    CHECK((im.Tc.topLeftCorner(n, n) - env.model().A).cwiseAbs().maxCoeff() < kModelTolerance);
    CHECK((im.Bc.topRows(n) - env.model().B).cwiseAbs().maxCoeff() < kModelTolerance);
    CHECK(im.Tr.maxCoeff() < kModelTolerance);
  }
  // Measurement noise: a white open-loop input is not predicted by the past, so without the
  // excitation the B column has no relevant instrument (rejected, or far wider bounds).
  spec.noise.std = {1e-3};
  double width[2] = {0.0, 0.0};
  for (const bool excitation : {true, false}) {
    Environment env(spec, 1, 0);
    LearningAgent agent(spec, env, nullptr, 1, 0);
    RecordingFilter filter;
    ModelHandoff handoff(spec, agent.task(), agent.supervisor_K(), filter);
    drive_instrumental(env, handoff, 4000, excitation);
    width[excitation ? 0 : 1] =
        filter.models > 0 ? filter.model_.Br.topRows(n).maxCoeff() : 1e300;
    if (excitation) {
      REQUIRE(filter.models > 1);
      CHECK(((filter.model_.Bc.topRows(n) - env.model().B).cwiseAbs().array() <=
             filter.model_.Br.topRows(n).array())
                .all());
    }
  }
  INFO("largest B half-width with the excitation " << width[0] << ", without " << width[1]);
  CHECK(width[1] > 10.0 * width[0]);
}
