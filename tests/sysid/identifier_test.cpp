// scl::sysid::LeastSquaresIdentifier (SPEC §5) against batch least squares by Householder QR of
// the stacked regressor (growing, sliding and forgetting windows), the exact model on noise-free
// data, the first-estimate count, coverage of the true parameters by the bounds under Gaussian
// noise of known σ, and degenerate input (a zero input column, NaN samples).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>

#include "common/rng.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "sysid_test_util.hpp"

using scl::Rng;
using scl::sysid::batch_least_squares;
using scl::sysid::BoundType;
using scl::sysid::coverage;
using scl::sysid::IdentifierOptions;
using scl::sysid::LeastSquaresIdentifier;
using scl::sysid::UncertainModel;
using scl::sysid::Window;
namespace t = scl::sysid::test;

namespace {

// Growing and forgetting windows rotate rows into the R factor (no normal equations): they agree
// with batch Householder QR to a small multiple of κ(Φ̃)·ε; measured ~1e-13 on these systems.
constexpr double kGrowingTol = 1e-9;
// The sliding window solves the normal equations of running sums: κ(G̃)·ε = κ(Φ̃)²·ε.
constexpr double kSlidingTol = 1e-8;
constexpr double kForgettingTol = 1e-8;
// Noise-free data: the estimate is the truth up to the rounding of the solve.
constexpr double kExactTol = 1e-9;

Eigen::MatrixXd ab(const UncertainModel& m) {
  Eigen::MatrixXd M(m.A.rows(), m.A.cols() + m.B.cols());
  M << m.A, m.B;
  return M;
}
Eigen::MatrixXd dab(const UncertainModel& m) {
  Eigen::MatrixXd M(m.dA.rows(), m.dA.cols() + m.dB.cols());
  M << m.dA, m.dB;
  return M;
}

struct Agreement {
  double estimate{0.0};  ///< max relative difference of [A B] and F
  double bound{0.0};     ///< max relative difference of [dA dB] and dF
};

Agreement compare(const UncertainModel& online, const UncertainModel& batch) {
  REQUIRE(online.valid);
  REQUIRE(batch.valid);
  return {std::max(t::rel_diff(ab(online), ab(batch)), t::rel_diff(online.F, batch.F)),
          std::max(t::rel_diff(dab(online), dab(batch)), t::rel_diff(online.dF, batch.dF))};
}

UncertainModel batch(const IdentifierOptions& o, const t::Data& d,
                     const Eigen::VectorXd& w = Eigen::VectorXd()) {
  return batch_least_squares(o, d.X, d.U, d.X_next, d.R, d.R_next, w);
}

}  // namespace

TEST_CASE("Growing window equals batch QR least squares: estimates and bounds", "[sysid]") {
  SECTION("random stable 6-state, 3-input plant and a 2-state oscillator, noisy") {
    Rng rng(11);
    const t::System sys = t::random_system(rng, 6, 3);
    t::SimOptions sim;
    sim.process_noise = 0.05;
    sim.reference_noise = 0.01;
    const t::Data d = t::simulate(sys, 3000, rng, sim);
    double worst = 0.0;
    for (auto bound : {BoundType::kUniform, BoundType::kNormal}) {
      IdentifierOptions o;
      o.bound = bound;
      LeastSquaresIdentifier id(o, 6, 3, 2);
      Eigen::Index fed = 0;
      for (Eigen::Index k : {id.first_estimate_after(), Eigen::Index{1000}, Eigen::Index{3000}}) {
        t::feed(id, d, fed, k);
        fed = k;
        const Agreement a = compare(id.model(), batch(o, d.window(0, k)));
        INFO("k = " << k << ": estimate " << a.estimate << ", bound " << a.bound);
        CHECK(a.estimate < kGrowingTol);
        CHECK(a.bound < kGrowingTol);
        CHECK(id.model().samples == k);
        worst = std::max({worst, a.estimate, a.bound});
      }
      // The estimate is not the truth (noise), and the bounds are not degenerate.
      CHECK(t::rel_diff(id.model().A, sys.A) > 1e-4);
      CHECK(id.model().dA.minCoeff() > 0.0);
    }
    WARN("random 6-state plant, growing window vs batch QR: worst relative difference " << worst);
  }
  SECTION("3-mass-spring-damper, dt = 0.01, 15000 steps, PE N(0, 1.5), process noise") {
    Rng rng(12);
    const t::System sys = t::three_msd(0.01);
    t::SimOptions sim;
    sim.input_std = 1.5;
    sim.process_noise = 1e-4;
    sim.reference_noise = 1e-4;
    const t::Data d = t::simulate(sys, 15000, rng, sim);
    IdentifierOptions o;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    t::feed(id, d, 0, d.size());
    const Agreement a = compare(id.model(), batch(o, d));
    WARN("3-MSD growing window vs batch QR after 15000 samples: estimate "
         << a.estimate << ", bound " << a.bound
         << " (relative, Frobenius); rcond(G~) = " << id.plant_rcond());
    CHECK(a.estimate < kGrowingTol);
    CHECK(a.bound < kGrowingTol);
  }
}

TEST_CASE("Noise-free data give the true A, B, F", "[sysid]") {
  Rng rng(21);
  const t::System sys = t::random_system(rng, 6, 3);
  const t::Data d = t::simulate(sys, 2000, rng, {});
  for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
    IdentifierOptions o;
    o.window = w;
    o.window_length = 700;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    t::feed(id, d, 0, d.size());
    INFO("window " << static_cast<int>(w));
    REQUIRE(id.model().valid);
    CHECK(t::rel_diff(id.model().A, sys.A) < kExactTol);
    CHECK(t::rel_diff(id.model().B, sys.B) < kExactTol);
    CHECK(t::rel_diff(id.model().F, sys.F) < kExactTol);
    // The bounds are rounding-level; with the rounding allowance every entry is covered.
    CHECK(id.model().dA.maxCoeff() < 1e-6);
    CHECK(coverage(id.model(), sys.A, sys.B, sys.F, 1e-9) == 1.0);
  }
  SECTION("3-mass-spring-damper") {
    Rng rng2(22);
    const t::System msd = t::three_msd(0.01);
    t::SimOptions sim;
    sim.input_std = 1.5;
    const t::Data dm = t::simulate(msd, 3000, rng2, sim);
    LeastSquaresIdentifier id(IdentifierOptions{}, 6, 3, 2);
    t::feed(id, dm, 0, dm.size());
    CHECK(t::rel_diff(id.model().A, msd.A) < kExactTol);
    CHECK(t::rel_diff(id.model().B, msd.B) < kExactTol);
    CHECK(t::rel_diff(id.model().F, msd.F) < kExactTol);
  }
}

TEST_CASE("Sliding window equals batch least squares on the last window_length samples",
          "[sysid]") {
  Rng rng(31);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  sim.reference_noise = 0.01;
  const t::Data d = t::simulate(sys, 6000, rng, sim);
  IdentifierOptions o;
  o.window = Window::kSliding;
  o.window_length = 600;
  LeastSquaresIdentifier id(o, 6, 3, 2);
  REQUIRE(id.first_estimate_after() == 522);
  Eigen::Index fed = 0;
  double worst = 0.0;
  // Before the window is full, at its first slide, around restarts of the exact sums (every 600
  // samples), and late.
  for (Eigen::Index k : {522, 600, 601, 1199, 1200, 1201, 2000, 6000}) {
    t::feed(id, d, fed, k);
    fed = k;
    const Eigen::Index begin = std::max<Eigen::Index>(0, k - o.window_length);
    const Agreement a = compare(id.model(), batch(o, d.window(begin, k)));
    INFO("k = " << k << ": estimate " << a.estimate << ", bound " << a.bound);
    CHECK(a.estimate < kSlidingTol);
    CHECK(a.bound < kSlidingTol);
    CHECK(id.effective_samples() == static_cast<double>(k - begin));
    worst = std::max({worst, a.estimate, a.bound});
  }
  WARN("sliding window (600) vs batch QR on the window: worst relative difference " << worst);
}

TEST_CASE("Exponential forgetting equals weighted batch least squares", "[sysid]") {
  Rng rng(41);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  sim.reference_noise = 0.01;
  const t::Data d = t::simulate(sys, 4000, rng, sim);
  IdentifierOptions o;
  o.window = Window::kForgetting;
  o.forgetting = 0.995;
  LeastSquaresIdentifier id(o, 6, 3, 2);
  Eigen::Index fed = 0;
  double worst = 0.0;
  for (Eigen::Index k :
       {Eigen::Index{id.first_estimate_after()}, Eigen::Index{1500}, Eigen::Index{4000}}) {
    t::feed(id, d, fed, k);
    fed = k;
    Eigen::VectorXd w(k);
    double n_eff = 0.0;
    for (Eigen::Index j = 0; j < k; ++j) {
      w(j) = std::pow(o.forgetting, static_cast<double>(k - 1 - j));
      n_eff += w(j);
    }
    const Agreement a = compare(id.model(), batch(o, d.window(0, k), w));
    INFO("k = " << k << ": estimate " << a.estimate << ", bound " << a.bound);
    CHECK(a.estimate < kForgettingTol);
    CHECK(a.bound < kForgettingTol);
    CHECK(id.effective_samples() == Approx(n_eff).epsilon(1e-12));
    worst = std::max({worst, a.estimate, a.bound});
  }
  WARN("forgetting (0.995) vs weighted batch QR: worst relative difference " << worst);
}

TEST_CASE("First estimate exactly after ceil(sample_factor (p² + n(n+m))) samples", "[sysid]") {
  struct Case {
    double factor;
    Eigen::Index n, m, p;
    std::int64_t expected;
  };
  for (const Case& c : {Case{9.0, 6, 3, 2, 522}, Case{1.3, 6, 3, 2, 76}, Case{0.7, 2, 1, 2, 7},
                        Case{2.0, 3, 0, 0, 18}, Case{5.5, 4, 2, 2, 154}}) {
    for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
      INFO("factor " << c.factor << ", n " << c.n << ", m " << c.m << ", p " << c.p << ", window "
                     << static_cast<int>(w));
      IdentifierOptions o;
      o.window = w;
      o.sample_factor = c.factor;
      o.window_length = 200;
      LeastSquaresIdentifier id(o, c.n, c.m, c.p);
      CHECK(id.first_estimate_after() == c.expected);
      Rng rng(51);
      t::System sys = t::random_system(rng, c.n, c.m);
      sys.F = Eigen::MatrixXd::Identity(c.p, c.p) * 0.9;
      if (c.p == 2) sys.F = t::oscillator(0.3);
      t::SimOptions sim;
      sim.process_noise = 0.01;
      const t::Data d = t::simulate(sys, c.expected, rng, sim);
      t::feed(id, d, 0, c.expected - 1);
      CHECK_FALSE(id.model().valid);
      CHECK(id.observe(d.X.col(c.expected - 1), d.U.col(c.expected - 1),
                       d.X_next.col(c.expected - 1), d.R.col(c.expected - 1),
                       d.R_next.col(c.expected - 1)));
      CHECK(id.model().valid);
      CHECK(id.model().samples == c.expected);
    }
  }
}

TEST_CASE("Coverage of the true parameters under Gaussian noise of known sigma", "[sysid]") {
  // The OLS estimate of each entry is ~ N(θ, std²) (exactly so for a fixed design; here
  // asymptotically), so |θ − θ̂| <= c·std with probability 2Φ(c) − 1: 0.917 for c = √3 and
  // 0.9973 for c = 3 when σ is known; σ̂ from the residuals costs a little.
  constexpr int kSeeds = 40;
  constexpr Eigen::Index kSamples = 1000;
  constexpr double kSigma = 0.1;  // process noise std on every state
  double uniform_sum = 0.0, normal_sum = 0.0, uniform_min = 1.0, normal_min = 1.0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    Rng rng(1000 + static_cast<std::uint64_t>(seed));
    const t::System sys = t::random_system(rng, 6, 3);
    t::SimOptions sim;
    sim.process_noise = kSigma;
    sim.reference_noise = 0.01;
    const t::Data d = t::simulate(sys, kSamples, rng, sim);
    LeastSquaresIdentifier id(IdentifierOptions{}, 6, 3, 2);
    t::feed(id, d, 0, d.size());
    REQUIRE(id.model().valid);
    // λ = 3 normal bounds: the same estimate with the bounds scaled by 3/√3 (checked once
    // against an identifier configured that way).
    UncertainModel normal = id.model();
    const double ratio = 3.0 / std::sqrt(3.0);
    normal.dA *= ratio;
    normal.dB *= ratio;
    normal.dF *= ratio;
    if (seed == 0) {
      IdentifierOptions o;
      o.bound = BoundType::kNormal;
      o.lambda = 3.0;
      LeastSquaresIdentifier b(o, 6, 3, 2);
      t::feed(b, d, 0, d.size());
      CHECK(b.model().A == id.model().A);
      CHECK(t::rel_diff(b.model().dA, normal.dA) < 1e-15);
      CHECK(t::rel_diff(b.model().dF, normal.dF) < 1e-15);
    }
    const double cu = coverage(id.model(), sys.A, sys.B, sys.F);
    const double cn = coverage(normal, sys.A, sys.B, sys.F);
    uniform_sum += cu;
    normal_sum += cn;
    uniform_min = std::min(uniform_min, cu);
    normal_min = std::min(normal_min, cn);
  }
  const double uniform_mean = uniform_sum / kSeeds;
  const double normal_mean = normal_sum / kSeeds;
  WARN("coverage over " << kSeeds << " seeds x " << kSamples << " samples (58 + 4 entries): √3σ "
                        << "(uniform) mean " << uniform_mean << ", min " << uniform_min
                        << "; 3σ (normal) mean " << normal_mean << ", min " << normal_min
                        << " (Gaussian theory 0.917, 0.997)");
  CHECK(uniform_mean > 0.8);
  CHECK(uniform_mean < 0.98);
  CHECK(normal_mean >= 0.95);
  CHECK(uniform_min > 0.5);
}

TEST_CASE("coverage(): literal count, NaN when invalid, size checks", "[sysid]") {
  UncertainModel m;
  m.A = Eigen::MatrixXd::Zero(2, 2);
  m.dA = Eigen::MatrixXd::Constant(2, 2, 0.1);
  m.B = Eigen::MatrixXd::Zero(2, 1);
  m.dB = Eigen::MatrixXd::Constant(2, 1, 0.1);
  m.F = Eigen::MatrixXd::Zero(0, 0);
  m.dF = m.F;
  CHECK(std::isnan(coverage(m, m.A, m.B, m.F)));
  m.valid = true;
  Eigen::MatrixXd A = m.A;
  A(0, 0) = 0.1;   // on the bound: covered
  A(1, 1) = -0.2;  // outside
  CHECK(coverage(m, A, m.B, m.F) == Approx(5.0 / 6.0));
  CHECK_THROWS_AS(coverage(m, Eigen::MatrixXd::Zero(3, 2), m.B, m.F), std::invalid_argument);
}

TEST_CASE("A singular regression keeps the previous estimate; NaN samples are ignored", "[sysid]") {
  Rng rng(61);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  sim.reference_noise = 0.01;
  t::Data d = t::simulate(sys, 3000, rng, sim);
  t::SimOptions no_input = sim;
  no_input.input_std = 0.0;
  const t::Data z = t::simulate(sys, 3000, rng, no_input);  // u ≡ 0: B is not identifiable

  SECTION("zero input from the start: never valid, no NaN, valid once excited") {
    for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
      IdentifierOptions o;
      o.window = w;
      o.window_length = 600;
      LeastSquaresIdentifier id(o, 6, 3, 2);
      t::feed(id, z, 0, 1500);
      CHECK_FALSE(id.model().valid);
      CHECK(id.failed_solves() > 0);
      CHECK(id.model().A.allFinite());
      CHECK(id.model().dB.allFinite());
      t::feed(id, d, 0, 1500);
      CHECK(id.model().valid);
    }
  }
  SECTION("sliding window that becomes singular keeps its last estimate") {
    IdentifierOptions o;
    o.window = Window::kSliding;
    o.window_length = 600;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    t::feed(id, d, 0, 1500);
    REQUIRE(id.model().valid);
    // A window that still holds a little excitation is solvable, then the last excited sample
    // leaves: from there on the estimate is frozen and every solve fails (the reference
    // regression keeps being solved, so one failure per step).
    const Eigen::Index window = o.window_length;
    t::feed(id, z, 0, 2 * window);
    const UncertainModel frozen = id.model();
    const std::int64_t failed = id.failed_solves();
    t::feed(id, z, 2 * window, 2 * window + 50);
    CHECK(id.model().valid);
    CHECK(id.failed_solves() == failed + 50);
    CHECK(id.model().A == frozen.A);
    CHECK(id.model().B == frozen.B);
    CHECK(id.model().dB == frozen.dB);
    CHECK(id.plant_rcond() < o.min_rcond);
  }
  SECTION("NaN or infinite samples are ignored and counted") {
    IdentifierOptions o;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    LeastSquaresIdentifier clean(o, 6, 3, 2);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    for (Eigen::Index k = 0; k < 1000; ++k) {
      if (k % 100 == 7) {
        Eigen::VectorXd bad = d.X.col(k);
        bad(k % 6) = (k % 200 == 7) ? nan : inf;
        id.observe(bad, d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
        Eigen::VectorXd bad_r = d.R_next.col(k);
        bad_r(0) = nan;
        id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), bad_r);
      }
      id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
      clean.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
    }
    CHECK(id.rejected_samples() == 20);
    CHECK(id.model().samples == 1000);
    REQUIRE(id.model().valid);
    CHECK(id.model().A == clean.model().A);
    CHECK(id.model().dB == clean.model().dB);
  }
}

TEST_CASE("Sliding window: cancellation in the running sums is counted in the condition",
          "[sysid]") {
  // Noise-free data whose scale decays by 0.97 per step (1e-8 per 600-sample window): the
  // subtractions leave residue of order ε·(energy removed), far above the energy left in the
  // window. The effective rcond (rcond(G̃)·min ρ_j) rejects those solves instead of returning
  // garbage; every accepted estimate is within κ_eff·ε <= ~1e-3 of the truth. (Without the ρ
  // factor, min_rcond = 0, the worst accepted estimate is off by ~30 on this data.)
  Rng rng(65);
  const t::System sys = t::random_system(rng, 6, 3);
  t::Data d = t::simulate(sys, 3000, rng, {});
  for (Eigen::Index k = 0; k < d.size(); ++k) {
    const double s = std::pow(0.97, static_cast<double>(k));
    d.X.col(k) *= s;
    d.U.col(k) *= s;
    d.X_next.col(k) *= s;
    d.R.col(k) *= s;
    d.R_next.col(k) *= s;
  }
  IdentifierOptions o;
  o.window = Window::kSliding;
  o.window_length = 600;
  LeastSquaresIdentifier id(o, 6, 3, 2);
  double worst = 0.0;
  for (Eigen::Index k = 0; k < d.size(); ++k) {
    const std::int64_t failed = id.failed_solves();
    id.observe(d.X.col(k), d.U.col(k), d.X_next.col(k), d.R.col(k), d.R_next.col(k));
    if (id.model().valid && id.failed_solves() == failed) {
      worst = std::max(worst, t::rel_diff(ab(id.model()), [&] {
                         Eigen::MatrixXd M(6, 9);
                         M << sys.A, sys.B;
                         return M;
                       }()));
    }
  }
  CHECK(id.failed_solves() > 0);
  CHECK(worst < 1e-2);
  // Right after a restart of the sums (k = 3000 = 5 windows) the window is exact again.
  CHECK(t::rel_diff(id.model().A, sys.A) < kSlidingTol);
}

TEST_CASE("reset() forgets everything", "[sysid]") {
  Rng rng(71);
  const t::System sys = t::random_system(rng, 6, 3);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  const t::Data d = t::simulate(sys, 2000, rng, sim);
  for (Window w : {Window::kGrowing, Window::kSliding, Window::kForgetting}) {
    IdentifierOptions o;
    o.window = w;
    o.window_length = 700;
    LeastSquaresIdentifier id(o, 6, 3, 2);
    LeastSquaresIdentifier fresh(o, 6, 3, 2);
    t::feed(id, d, 0, 1300);
    id.reset();
    CHECK_FALSE(id.model().valid);
    CHECK(id.model().samples == 0);
    CHECK(id.effective_samples() == 0.0);
    t::feed(id, d, 1000, 2000);
    t::feed(fresh, d, 1000, 2000);
    REQUIRE(id.model().valid);
    CHECK(id.model().A == fresh.model().A);
    CHECK(id.model().dF == fresh.model().dF);
  }
}

TEST_CASE("No reference (p = 0) and no input (m = 0)", "[sysid]") {
  Rng rng(81);
  t::System sys = t::random_system(rng, 4, 0);
  sys.F.resize(0, 0);
  t::SimOptions sim;
  sim.process_noise = 0.05;
  sim.initial_std = 3.0;
  const t::Data d = t::simulate(sys, 400, rng, sim);
  IdentifierOptions o;
  LeastSquaresIdentifier id(o, 4, 0, 0);
  t::feed(id, d, 0, d.size());
  REQUIRE(id.model().valid);
  CHECK(id.model().B.cols() == 0);
  CHECK(id.model().F.size() == 0);
  const Agreement a = compare(id.model(), batch(o, d));
  CHECK(a.estimate < kGrowingTol);
  CHECK(a.bound < kGrowingTol);
}

TEST_CASE("Invalid options and sizes are rejected", "[sysid]") {
  auto rejected = [](auto mutate, const char* field) {
    IdentifierOptions o;
    mutate(o);
    std::string why;
    CHECK_FALSE(o.is_valid(&why));
    CHECK(why.find(field) != std::string::npos);
    CHECK_THROWS_AS(LeastSquaresIdentifier(o, 2, 1, 2), std::invalid_argument);
  };
  CHECK(IdentifierOptions{}.is_valid());
  rejected([](IdentifierOptions& o) { o.window_length = 0; }, "window_length");
  rejected([](IdentifierOptions& o) { o.forgetting = 0.0; }, "forgetting");
  rejected([](IdentifierOptions& o) { o.forgetting = 1.01; }, "forgetting");
  rejected([](IdentifierOptions& o) { o.sample_factor = -1.0; }, "sample_factor");
  rejected([](IdentifierOptions& o) { o.sample_factor = std::nan(""); }, "sample_factor");
  rejected([](IdentifierOptions& o) { o.lambda = 0.0; }, "lambda");
  rejected([](IdentifierOptions& o) { o.min_rcond = -1.0; }, "min_rcond");
  IdentifierOptions sliding;
  sliding.window = Window::kSliding;
  sliding.window_length = 3;  // = n + m: never solvable
  CHECK_THROWS_AS(LeastSquaresIdentifier(sliding, 2, 1, 2), std::invalid_argument);
  CHECK_THROWS_AS(LeastSquaresIdentifier(IdentifierOptions{}, 0, 1, 2), std::invalid_argument);
  CHECK_THROWS_AS(LeastSquaresIdentifier(IdentifierOptions{}, 2, -1, 2), std::invalid_argument);
  LeastSquaresIdentifier id(IdentifierOptions{}, 2, 1, 2);
  const Eigen::VectorXd v2 = Eigen::VectorXd::Ones(2), v1 = Eigen::VectorXd::Ones(1);
  CHECK_NOTHROW(id.observe(v2, v1, v2, v2, v2));
  CHECK_THROWS_AS(id.observe(v1, v1, v2, v2, v2), std::invalid_argument);
  CHECK_THROWS_AS(id.observe(v2, v2, v2, v2, v2), std::invalid_argument);
  CHECK_THROWS_AS(id.observe(v2, v1, v2, v2, v1), std::invalid_argument);
}
