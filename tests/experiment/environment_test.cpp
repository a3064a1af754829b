#include "experiment/environment.hpp"

#include <catch2/catch.hpp>
#include <limits>

#include "experiment/stages.hpp"

using namespace scl;
using namespace scl::experiment;

namespace {
// Plant::step and the check below compute A x + B u with the same products but through
// different Eigen expressions; they may differ in the last bits.
constexpr double kStepTolerance = 1e-14;
}  // namespace

TEST_CASE("environment: a step is x' = A x + B sat(u) of the discrete model, r' = F r",
          "[experiment]") {
  const StageSpec spec = scl_test::one_mass_stage();
  Environment env(spec, 1, 0);
  const plant::LtiModel model = build_plant(spec.plant, spec.dt);
  const Eigen::Index n = model.A.rows(), p = env.reference().p();
  REQUIRE(env.model().A == model.A);
  REQUIRE(env.model().B == model.B);
  Eigen::VectorXd y(n + p), y_next(n + p);
  env.reset(y);
  CHECK(y.head(n) == env.x());  // no noise: the measurement is the state
  CHECK(y.tail(p) == env.r());
  CHECK(env.x().cwiseAbs().maxCoeff() <= 0.25);  // inside the initial ranges
  for (const double u_in : {2.0, 9.0, -12.0}) {
    const Eigen::VectorXd x = env.x(), r = env.r();
    Eigen::VectorXd u = Eigen::VectorXd::Constant(1, u_in);
    env.saturate(u);
    CHECK(u(0) == std::clamp(u_in, -5.0, 5.0));
    env.step(u, y_next);
    const Eigen::VectorXd expected = model.A * x + model.B * u;
    CHECK((env.x() - expected).cwiseAbs().maxCoeff() <= kStepTolerance);
    CHECK((env.r() - env.reference().F() * r).cwiseAbs().maxCoeff() <= kStepTolerance);
    CHECK(y_next.head(n) == env.x());
    CHECK(y_next.tail(p) == env.r());
  }
}

TEST_CASE("environment: the same seed repeats the episode, noise is on the plant states only",
          "[experiment]") {
  StageSpec spec = scl_test::one_mass_stage();
  spec.noise.std = {0.01};
  Environment a(spec, 5, 1), b(spec, 5, 1), c(spec, 6, 1);
  const Eigen::Index n = a.x().size(), p = a.reference().p();
  Eigen::VectorXd ya(n + p), yb(n + p), yc(n + p);
  a.reset(ya);
  b.reset(yb);
  c.reset(yc);
  CHECK(ya == yb);
  CHECK(a.x() == b.x());
  CHECK_FALSE(a.x() == c.x());
  CHECK(ya.head(n) != a.x());                               // measured with noise
  CHECK(ya.tail(p) == a.r());                               // the reference is known exactly
  CHECK((ya.head(n) - a.x()).cwiseAbs().maxCoeff() < 0.1);  // 10 σ
}

TEST_CASE("environment: fatal set and divergence", "[experiment]") {
  StageSpec spec = scl_test::one_mass_stage();
  spec.initial_state = {{{"m3.x"}, 0.5, 0.5}};  // on the fatal bound (bounds are closed)
  Environment env(spec, 1, 0);
  Eigen::VectorXd y(env.x().size() + env.reference().p());
  env.reset(y);
  CHECK(env.in_fatal_set());
  CHECK_FALSE(env.diverged(1e6));
  CHECK(env.diverged(0.1));
  spec.initial_state = {{{"m3.x"}, 0.49, 0.49}};
  Environment inside(spec, 1, 0);
  inside.reset(y);
  CHECK_FALSE(inside.in_fatal_set());
  spec.fatal_bounds.clear();
  spec.initial_state = {{{"m3.x"}, 7.0, 7.0}};
  Environment unbounded(spec, 1, 0);
  unbounded.reset(y);
  CHECK_FALSE(unbounded.in_fatal_set());
}
