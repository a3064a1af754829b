#include "experiment/model_prior.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/rng.hpp"
#include "experiment/environment.hpp"
#include "experiment/run.hpp"
#include "experiment/stages.hpp"
#include "plant/mass_spring_damper.hpp"
#include "sysid/least_squares_identifier.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {

// The MSD safe curriculum's identifier (configs/msd/safe_curriculum.yaml): growing window, 3σ.
sysid::IdentifierOptions safe_curriculum_identifier() {
  sysid::IdentifierOptions o;
  o.sample_factor = 2;
  o.bound = sysid::BoundType::kNormal;
  o.lambda = 3;
  return o;
}

// Identifies the discrete plant (A, B) from `steps` noisy transitions under random inputs, as a
// stage would (measurement noise σ on every state, no reference).
sysid::UncertainModel identify(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, int steps,
                               double noise, double input_std, double feedback,
                               std::uint64_t seed) {
  sysid::LeastSquaresIdentifier id(safe_curriculum_identifier(), A.rows(), B.cols(), 0);
  Rng rng(seed);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(A.rows()), x_next(A.rows()), y(A.rows()),
                  y_next(A.rows()), u(B.cols()), none(0);
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    x(i) = rng.uniform(-0.2, 0.2);
    y(i) = x(i) + rng.normal(0.0, noise);
  }
  for (int k = 0; k < steps; ++k) {
    for (Eigen::Index i = 0; i < u.size(); ++i) u(i) = rng.normal(0.0, input_std) - feedback * y(i % y.size());
    x_next = A * x + B * u;
    for (Eigen::Index i = 0; i < x.size(); ++i) y_next(i) = x_next(i) + rng.normal(0.0, noise);
    id.observe(y, u, y_next, none, none);
    x = x_next;
    y = y_next;
  }
  REQUIRE(id.model().valid);
  return id.model();
}

plant::LtiModel msd(std::vector<plant::Mass> masses, double dt) {
  plant::MsdParams p;
  p.masses = std::move(masses);
  return plant::discretise(plant::mass_spring_damper(p), dt);
}

bool contains(const sysid::UncertainModel& m, const plant::LtiModel& truth,
              const Eigen::MatrixXd& F) {
  const bool ok = sysid::coverage(m, truth.A, truth.B, F) == 1.0;
  if (!ok) {
    UNSCOPED_INFO("A - Â:\n" << (truth.A - m.A) << "\ndA:\n" << m.dA);
    UNSCOPED_INFO("B - B̂:\n" << (truth.B - m.B) << "\ndB:\n" << m.dB);
  }
  return ok;
}

}  // namespace

TEST_CASE("carried prior: the next MSD curriculum stage's true model lies inside",
          "[experiment]") {
  // Thesis Table 1 masses, inserted at the wall stage by stage (configs/msd/*curriculum.yaml).
  const plant::Mass m1{"m1", 0.3, -1, 6}, m2{"m2", 0.8, 3, -1}, m3{"m3", 0.4, 4, 3};
  const std::vector<std::vector<plant::Mass>> stages{{m3}, {m2, m3}, {m1, m2, m3}};
  const double dt = 0.01;
  const CarrySpec carry;  // the defaults: margin 0.01, new entries I ± 1 / 0 ± 1
  const Eigen::MatrixXd F = Eigen::MatrixXd::Zero(0, 0);
  for (std::size_t s = 0; s + 1 < stages.size(); ++s) {
    INFO("stage " << s << " -> " << s + 1);
    const plant::LtiModel prev = msd(stages[s], dt), next = msd(stages[s + 1], dt);
    // Where each previous state sits in the next stage (new masses come first, positions
    // before velocities).
    std::vector<Eigen::Index> at;
    for (const auto& name : prev.state_names) at.push_back(plant::index_of(next.state_names, name));
    double change = 0.0;  // the plant changes: carried entries differ at O(dt²) in the ZOH
    for (Eigen::Index i = 0; i < prev.A.rows(); ++i)
      for (Eigen::Index j = 0; j < prev.A.cols(); ++j)
        change = std::max(change, std::abs(prev.A(i, j) - next.A(at[i], at[j])));
    CHECK(change > 1e-4);
    const sysid::UncertainModel est = identify(prev.A, prev.B, 4000, 0.0012, 1.5, 2.0, 17 + s);
    REQUIRE(contains(est, prev, F));
    const sysid::UncertainModel prior = carried_prior(carry, est, prev.state_names,
                                                      prev.input_names, next.state_names,
                                                      next.input_names, F);
    CHECK(contains(prior, next, F));
    // Carried entries are far tighter than the new ones.
    for (Eigen::Index i = 0; i < next.A.rows(); ++i)
      for (Eigen::Index j = 0; j < next.A.cols(); ++j) {
        const bool carried = std::find(at.begin(), at.end(), i) != at.end() &&
                             std::find(at.begin(), at.end(), j) != at.end();
        if (carried)
          CHECK(prior.dA(i, j) < 0.02);
        else
          CHECK(prior.dA(i, j) == carry.new_radius);
      }
  }
}

TEST_CASE("carried prior: a seeded generated plant pair, and bounds rules for new entries",
          "[experiment]") {
  // A random Hurwitz plant (n = 3, m = 1) and the same plant with a state and an input added
  // and coupled to it: the old entries' continuous values are kept.
  Rng rng(2024);
  const Eigen::Index n = 3;
  Eigen::MatrixXd Ac(n, n), Bc(n, 1);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) Ac(i, j) = rng.uniform(-2.0, 2.0);
    Bc(i, 0) = rng.uniform(-1.0, 1.0);
  }
  Ac -= 4.0 * Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd Ac2 = Eigen::MatrixXd::Zero(n + 1, n + 1), Bc2 = Eigen::MatrixXd::Zero(n + 1, 2);
  Ac2.bottomRightCorner(n, n) = Ac;
  Bc2.bottomRightCorner(n, 1) = Bc;
  for (Eigen::Index j = 0; j <= n; ++j) Ac2(0, j) = rng.uniform(-2.0, 2.0);
  for (Eigen::Index i = 1; i <= n; ++i) Ac2(i, 0) = rng.uniform(-2.0, 2.0);
  Ac2(0, 0) -= 4.0;
  Bc2(0, 0) = rng.uniform(0.5, 1.0);
  plant::LtiParams p1{Ac, Bc, {"a", "b", "c"}, {"u"}, false};
  plant::LtiParams p2{Ac2, Bc2, {"new", "a", "b", "c"}, {"v", "u"}, false};
  const double dt = 0.01;
  const plant::LtiModel prev = plant::discretise(plant::make_lti(p1), dt);
  const plant::LtiModel next = plant::discretise(plant::make_lti(p2), dt);
  const Eigen::MatrixXd F = Eigen::MatrixXd::Identity(1, 1);  // a constant reference
  const sysid::UncertainModel est = identify(prev.A, prev.B, 3000, 1e-4, 10.0, 0.0, 5);
  CarrySpec carry;
  const sysid::UncertainModel prior = carried_prior(carry, est, prev.state_names, prev.input_names,
                                                    next.state_names, next.input_names, F);
  CHECK(contains(prior, next, F));
  CHECK(prior.F == F);
  CHECK(prior.dF.cwiseAbs().maxCoeff() == 0.0);
  // A stated physical bound on the new input's column replaces the wide default.
  carry.bounds.push_back({{"*"}, {"v"}, -0.02, 0.02});
  const sysid::UncertainModel bounded = carried_prior(
      carry, est, prev.state_names, prev.input_names, next.state_names, next.input_names, F);
  CHECK(contains(bounded, next, F));
  CHECK(bounded.dB.col(0).maxCoeff() == Approx(0.02).epsilon(1e-12));
  CHECK(bounded.dB(1, 1) == prior.dB(1, 1));  // a carried entry: the rule does not apply
  // Nothing identified before: every entry from the rules and the default.
  sysid::UncertainModel none;
  const sysid::UncertainModel fresh = carried_prior(carry, none, {}, {}, next.state_names,
                                                    next.input_names, F);
  CHECK(contains(fresh, next, F));
  CHECK(fresh.A == Eigen::MatrixXd::Identity(n + 1, n + 1));
}

TEST_CASE("prior ∩ data: contains what both contain, never wider, data wins a conflict",
          "[experiment]") {
  Rng rng(3);
  sysid::UncertainModel a, b, out;
  for (auto* m : {&a, &b, &out}) {
    m->A.resize(4, 4);
    m->dA.resize(4, 4);
    m->B.resize(4, 2);
    m->dB.resize(4, 2);
    m->F = Eigen::MatrixXd::Identity(1, 1);
    m->dF = Eigen::MatrixXd::Zero(1, 1);
  }
  b.valid = true;
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::MatrixXd truth(4, 4);
    for (Eigen::Index i = 0; i < 16; ++i) truth(i) = rng.uniform(-1.0, 1.0);
    for (Eigen::Index i = 0; i < 16; ++i) {
      a.dA(i) = rng.uniform(0.0, 1.0);
      b.dA(i) = rng.uniform(0.0, 1e-3);
      a.A(i) = truth(i) + rng.uniform(-1.0, 1.0) * a.dA(i);
      b.A(i) = truth(i) + rng.uniform(-1.0, 1.0) * b.dA(i);
    }
    a.B.setZero();
    a.dB.setOnes();
    b.B.setConstant(0.5);
    b.dB.setConstant(0.1);
    REQUIRE(intersect(a, b, out) == 0);
    CHECK(out.valid);
    // The prior's ends computed once (as the handoff does) give the same bits.
    scl::sysid::UncertainModel same = out;
    REQUIRE(intersect(a, prior_ends(a), b, same) == 0);
    CHECK(std::memcmp(same.A.data(), out.A.data(), sizeof(double) * 16) == 0);
    CHECK(std::memcmp(same.dA.data(), out.dA.data(), sizeof(double) * 16) == 0);
    for (Eigen::Index i = 0; i < 16; ++i) {
      CHECK(std::abs(out.A(i) - truth(i)) <= out.dA(i));
      // Outward rounding of the ends may add a few ulps of the centre.
    CHECK(out.dA(i) <= std::min(a.dA(i), b.dA(i)) + 1e-14);
    }
    CHECK(out.B == b.B);
  }
  // Disjoint: the prior is wrong somewhere; the data's interval is taken and counted.
  b.B(0, 0) = 2.0;
  CHECK(intersect(a, b, out) == 1);
  CHECK(intersect(a, prior_ends(a), b, out) == 1);
  CHECK(out.B(0, 0) == 2.0);
  CHECK(out.dB(0, 0) == 0.1);
}

TEST_CASE("carried model: the filter is active from step 0 of every stage after the first",
          "[experiment]") {
  // A 1 → 2 → 3 mass curriculum with SHERPA, 3 s stages: in stages 2 and 3 the identifier's
  // first estimate (after 2·(p² + n(n+m)) samples) comes after 0.56 s and 1.16 s; before it the
  // filter works on the carried prior alone.
  RunSpec run_spec;
  StageSpec s1 = scl_test::one_mass_stage();
  s1.duration = 3;
  SherpaSpec sherpa;
  sherpa.restricted = {"m3.x"};
  sherpa.closeness = {{{"*.x", "*.v"}, 0.2}};
  // As configs/msd/safe_curriculum.yaml: without excite_last_resort the uncertified steps of
  // the prior phase apply an unexcited linear gain and the identifier's regression stays
  // rank-deficient (no first estimate at all).
  sherpa.model_backup = true;
  sherpa.last_resort = LastResortSpec::kModelGain;
  sherpa.excite_last_resort = true;
  s1.safety = sherpa;
  s1.noise.std = {0.0012};
  s1.sysid.options = safe_curriculum_identifier();
  s1.sysid.carry.enabled = true;
  StageSpec s2 = s1, s3 = s1;
  plant::MsdParams two, three;
  two.masses = {{"m2", 0.8, 3, -1}, {"m3", 0.4, 4, 3}};
  three.masses = {{"m1", 0.3, -1, 6}, {"m2", 0.8, 3, -1}, {"m3", 0.4, 4, 3}};
  s2.plant = two;
  s2.task.errors = {{"m2.x", "", 1e5}, {"m3.x", "ref", 1e5}};
  s2.task.agent_inputs = {"m2.f", "m3.f"};
  s3.plant = three;
  s3.task.errors = {{"m1.x", "", 1e5}, {"m2.x", "", 1e5}, {"m3.x", "ref", 1e5}};
  s3.task.agent_inputs = {"m1.f", "m2.f", "m3.f"};
  run_spec.stages = {s1, s2, s3};
  const RunRecord rec = run(run_spec, "test");
  REQUIRE(rec.stages.size() == 3);
  CHECK(rec.stages[0].safety_mode.front() == -1);  // nothing to carry into the first stage
  for (std::size_t i = 1; i < 3; ++i) {
    INFO("stage " << i);
    const StageRecord& st = rec.stages[i];
    REQUIRE(st.steps > 0);
    for (std::int64_t k = 0; k < st.steps; ++k) REQUIRE(st.safety_mode[static_cast<std::size_t>(k)] != -1);
    CHECK(st.metrics.first_model_time > 0.4);
    // The model the filter used holds the true plant from the first recorded step on.
    REQUIRE_FALSE(st.sysid_coverage.empty());
    CHECK(st.sysid_coverage.front() == 1.0);
    CHECK(st.metrics.sysid_coverage == 1.0);
    CHECK(st.metrics.prior_conflicts == 0);
  }
  // Without carry the later stages start unfiltered.
  for (auto& s : run_spec.stages) s.sysid.carry.enabled = false;
  const RunRecord off = run(run_spec, "test");
  CHECK(off.stages[1].safety_mode.front() == -1);
  CHECK(off.stages[2].safety_mode.front() == -1);
}
