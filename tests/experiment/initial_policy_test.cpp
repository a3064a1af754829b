// A stated stabilising start (agent.initial_policy, issue 19 must-show 4): policy iteration and
// online learning on open-loop-unstable plants start from a given gain or from the LQT gain of a
// stated prior model, never from the unstable open loop.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "common/rng.hpp"
#include "experiment/generated_plants.hpp"
#include "experiment/stage_runner.hpp"
#include "experiment/stages.hpp"
#include "linalg/dare.hpp"
#include "plant/lti.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

// Noise free, each PI update is the exact policy evaluation of the last gain on the stage's
// data, so the learned gain reaches K* to the accuracy of the least-squares solve (measured:
// below 1e-8 on these plants); 1e-6 leaves room for other libm/Eigen builds.
constexpr double kGainTolerance = 1e-6;

// One online stage (one episode, no resets) of 20 s at dt = 0.02 s on a generated plant, policy
// iteration, Q = I, R = I, γ = 0.995 (a 4 s horizon: K* stabilises every generated plant), x0
// uniform in [−1, 1], excitation N(0, 1) on every input.
StageSpec online_pi_stage(const scl_test::Generated& g, agent::Estimator estimator) {
  StageSpec s = scl_test::generated_stage(g, "online_pi", 1.0);
  s.dt = 0.02;
  s.duration = 20.0;
  s.task.discount = 0.995;
  s.learner.algorithm = agent::Algorithm::kPolicyIteration;
  s.learner.estimator = estimator;
  s.learner.sample_factor = 3;
  s.excitation = signal::GaussianExcitation{{0.0}, {1.0}};
  s.initial_state = {{{"*"}, -1.0, 1.0}};
  return s;
}

// A stabilising gain that is not K*: the undiscounted LQR of the true discrete plant with other
// weights (Q = 10 I, R = 0.1 I): what a user may have from an earlier design.
Eigen::MatrixXd other_lqr_gain(const StageSpec& s) {
  const plant::LtiModel d = build_plant(s.plant, s.dt);
  const auto n = d.A.rows(), m = d.B.cols();
  const linalg::DareResult lqr = linalg::solve_dare(
      d.A, d.B, 10.0 * Eigen::MatrixXd::Identity(n, n), 0.1 * Eigen::MatrixXd::Identity(m, m));
  REQUIRE(lqr.ok());
  REQUIRE(lqr.closed_loop_radius < 1.0);
  return lqr.K;
}

InitialGain gain_start(const Eigen::MatrixXd& K, Eigen::Index n) {
  InitialGain g;
  for (Eigen::Index j = 0; j < K.rows(); ++j) g.inputs.push_back("u" + std::to_string(j));
  for (Eigen::Index i = 0; i < n; ++i) g.states.push_back("x" + std::to_string(i));
  g.K = K;
  return g;
}

// ρ(A_d − B_d K) of the stage's true plant under the agent gain K (no supervisor, no reference).
double radius_under(const StageSpec& s, const Eigen::MatrixXd& K) {
  const auto task = agent::make_lqt_task(build_plant(s.plant, s.dt), signal::Reference({}, s.dt), s.task);
  return agent::closed_loop_radius(task, agent::full_gain(task, K, Eigen::MatrixXd(0, K.cols())));
}

// Every policy the stage applied stabilised the true plant: the initial one and each kernel
// update's (accepted or kept).
void check_safe_learning(const StageRecord& rec, double initial_radius) {
  CHECK_FALSE(rec.metrics.diverged);
  CHECK(initial_radius < 1.0);
  REQUIRE_FALSE(rec.updates.empty());
  for (const KernelUpdate& up : rec.updates) CHECK(up.closed_loop_radius < 1.0);
  CHECK(rec.metrics.stabilising);
  CHECK(rec.metrics.updates_rejected == 0);
}

}  // namespace

TEST_CASE("a generated unstable plant is learned online with PI from a stated stabilising gain",
          "[experiment][initial_policy]") {
  Rng rng(20261219);
  const scl_test::Generated g = scl_test::generate(rng);
  REQUIRE(g.rightmost > 0.0);  // open-loop unstable
  for (const agent::Estimator estimator : {agent::Estimator::kEpoch, agent::Estimator::kAllData}) {
    INFO("estimator " << (estimator == agent::Estimator::kEpoch ? "epoch" : "all_data") << ", n "
                      << g.A.rows() << ", m " << g.B.cols() << ", rightmost " << g.rightmost << "/s");
    StageSpec spec = online_pi_stage(g, estimator);
    const Eigen::MatrixXd K0 = other_lqr_gain(spec);
    spec.initial_policy = gain_start(K0, g.A.rows());
    StageContext ctx;
    ctx.seed = 7;
    const StageRecord rec = run_stage(spec, ctx);
    REQUIRE(rec.metrics.optimum_ok);
    // The start is the stated gain (on the plant states; 0 on the none-here references).
    const Eigen::Index nx = g.A.rows(), ma = g.B.cols();
    const Eigen::MatrixXd K_start = rec.initial_H.bottomRightCorner(ma, ma).ldlt().solve(
        rec.initial_H.bottomLeftCorner(ma, nx));
    CHECK((K_start - K0).norm() <= 1e-12 * K0.norm());
    const double start_error = gain_error(K_start, rec.optimum_K);
    INFO("gain error at the start " << start_error << ", final " << rec.metrics.gain_error << ", "
                                    << rec.updates.size() << " updates; " << rec.metrics.note);
    CHECK(start_error > 0.05);  // the start is not already the answer
    check_safe_learning(rec, radius_under(spec, K0));
    CHECK(rec.metrics.gain_error <= kGainTolerance);
    CHECK(rec.transfer_note.find("initial policy: the stated gain") != std::string::npos);
  }
}

TEST_CASE("the same plant from the open loop (H0 = I) is not learned safely by PI",
          "[experiment][initial_policy]") {
  // The contrast to the test above: from K0 = 0 the first policy evaluation is of the unstable
  // open loop, whose discounted cost is infinite; the state grows while it is estimated.
  // Measured: no update reaches a stabilising gain in the 20 s (final gain error 1, K = 0).
  Rng rng(20261219);
  const scl_test::Generated g = scl_test::generate(rng);
  const StageSpec spec = online_pi_stage(g, agent::Estimator::kAllData);
  StageContext ctx;
  ctx.seed = 7;
  const StageRecord rec = run_stage(spec, ctx);
  INFO("final gain error " << rec.metrics.gain_error << ", diverged " << rec.metrics.diverged
                           << ", " << rec.metrics.note);
  bool unsafe = rec.metrics.diverged;
  for (const KernelUpdate& up : rec.updates) unsafe = unsafe || !(up.closed_loop_radius < 1.0);
  CHECK(unsafe);
  CHECK_FALSE(rec.metrics.stabilising);
}

TEST_CASE("a generated unstable plant learned online with PI from a prior model's LQT gain",
          "[experiment][initial_policy]") {
  Rng rng(20261219);
  const scl_test::Generated g = scl_test::generate(rng);
  StageSpec spec = online_pi_stage(g, agent::Estimator::kAllData);
  // The prior: every entry of A and B off by up to ±20 % (a seeded factor per entry).
  Rng prior_rng(5);
  PriorModelPolicy prior;
  prior.A = g.A;
  prior.B = g.B;
  for (Eigen::Index i = 0; i < prior.A.size(); ++i) prior.A(i) *= prior_rng.uniform(0.8, 1.2);
  for (Eigen::Index i = 0; i < prior.B.size(); ++i) prior.B(i) *= prior_rng.uniform(0.8, 1.2);
  spec.initial_policy = prior;
  StageContext ctx;
  ctx.seed = 8;
  const StageRecord rec = run_stage(spec, ctx);
  REQUIRE(rec.metrics.optimum_ok);
  const Eigen::Index nx = g.A.rows(), ma = g.B.cols();
  const Eigen::MatrixXd K_start =
      rec.initial_H.bottomRightCorner(ma, ma).ldlt().solve(rec.initial_H.bottomLeftCorner(ma, nx));
  const double start_radius = radius_under(spec, K_start);
  INFO("start: gain error " << gain_error(K_start, rec.optimum_K) << ", radius " << start_radius
                            << "; final gain error " << rec.metrics.gain_error);
  CHECK(gain_error(K_start, rec.optimum_K) > 1e-3);  // the prior is wrong, and so is its gain
  check_safe_learning(rec, start_radius);
  CHECK(rec.metrics.gain_error <= kGainTolerance);
}

TEST_CASE("a stated initial policy wins over the transferred kernel", "[experiment][initial_policy]") {
  // Stage 2 of a curriculum states a gain: it starts from it, not from stage 1's kernel.
  const StageSpec first = scl_test::one_mass_stage();
  const StageRecord rec1 = run_stage(first, StageContext{});
  const Carry carry = carry_from(rec1, first.plant);
  StageSpec second = scl_test::two_mass_supervised_stage();
  InitialGain g;
  g.inputs = {"m3.f"};
  g.states = {"m3.x", "m3.v"};
  g.K = Eigen::MatrixXd{{2.0, 0.5}};
  second.initial_policy = g;
  StageContext ctx;
  ctx.stage_index = 1;
  ctx.previous = &carry;
  second.learner.learning = false;  // the start itself is what is checked
  const StageRecord rec2 = run_stage(second, ctx);
  CHECK(rec2.transfer_source.empty());
  CHECK(rec2.transfer_note.find("wins over the previous stage's kernel") != std::string::npos);
  // K = H_uu⁻¹ H_uX is the stated gain on m3.x, m3.v and 0 elsewhere.
  const auto& names = rec2.kernel_names;
  const Eigen::Index d = static_cast<Eigen::Index>(names.size()), nx = d - 1;
  const Eigen::MatrixXd K = rec2.initial_H.bottomRightCorner(1, 1).inverse() *
                            rec2.initial_H.bottomLeftCorner(1, nx);
  for (Eigen::Index j = 0; j < nx; ++j) {
    const std::string& s = names[static_cast<std::size_t>(j)];
    INFO(s);
    CHECK(K(0, j) == Approx(s == "m3.x" ? 2.0 : s == "m3.v" ? 0.5 : 0.0).margin(1e-14));
  }
  CHECK(rec2.final_K.isApprox(K));  // evaluation only: the stated gain is applied throughout
}
