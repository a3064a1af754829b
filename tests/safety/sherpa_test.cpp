#include "safety/sherpa.hpp"
#include "common/rng.hpp"

#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

using namespace scl;
using namespace scl::safety;

namespace {

// Double integrator x = [position, velocity], dt = 0.1, |u| <= 1, exact model (zero radii):
// the filter's certificates are then exact, so an adversarial agent must never reach the FSS.
constexpr double kDt = 0.1;

interval::IntervalModel double_integrator() {
  interval::IntervalModel m;
  m.Tc = Eigen::MatrixXd(2, 2);
  m.Tc << 1, kDt, 0, 1;
  m.Bc = Eigen::MatrixXd(2, 1);
  m.Bc << 0.5 * kDt * kDt, kDt;
  m.Tr = Eigen::MatrixXd::Zero(2, 2);
  m.Br = Eigen::MatrixXd::Zero(2, 1);
  return m;
}

SherpaParams params() {
  SherpaParams p;
  p.restricted = {0};
  p.fss_lower = Eigen::VectorXd::Constant(1, -1.0);
  p.fss_upper = Eigen::VectorXd::Constant(1, 1.0);
  p.reach = Eigen::VectorXd::Constant(1, 0.1);
  p.closeness = {0, 1};
  p.delta = Eigen::VectorXd::Constant(2, 0.2);
  p.h_min = 5;
  p.h_max = 40;
  p.excitation_mean = Eigen::VectorXd::Zero(1);
  p.excitation_radius = Eigen::VectorXd::Zero(1);
  p.noise_radius = Eigen::VectorXd::Zero(2);
  p.u_lower = Eigen::VectorXd::Constant(1, -1.0);
  p.u_upper = Eigen::VectorXd::Constant(1, 1.0);
  p.agent_rows = {0};
  return p;
}

Eigen::MatrixXd stabilising_gain() {
  Eigen::MatrixXd K(1, 2);
  K << 2.0, 2.5;  // poles well inside the unit circle for this double integrator
  return K;
}

}  // namespace

TEST_CASE("the SSS grows by sensor reach and skips risky states", "[safety]") {
  SafeSet s({0}, Eigen::VectorXd::Constant(1, -1.0), Eigen::VectorXd::Constant(1, 1.0), Eigen::VectorXd::Constant(1, 0.1));
  Eigen::VectorXd x(2), zero = Eigen::VectorXd::Zero(2);
  x << 0.2, 0.0;
  CHECK_FALSE(s.contains(x, zero));  // starts empty
  CHECK(s.observe(x));
  CHECK(s.lower()(0) == Approx(0.1));
  CHECK(s.upper()(0) == Approx(0.3));
  x(0) = 0.95;  // reach touches the FSS: risky, not added
  CHECK_FALSE(s.observe(x));
  CHECK(s.upper()(0) == Approx(0.3));
  x(0) = 1.5;
  CHECK(s.in_fss(x));
}

TEST_CASE("visited-state index: a box is close only inside a visited delta-box", "[safety]") {
  VisitedIndex idx({0, 1}, Eigen::VectorXd::Constant(2, 0.2));
  Eigen::VectorXd v(2), mid(2), rad(2);
  v << 0.05, 0.05;
  idx.add(v);
  mid << 0.1, 0.1;
  rad << 0.05, 0.05;
  CHECK(idx.close(mid, rad));   // |0.1 − 0.05| + 0.05 <= 0.2
  rad << 0.19, 0.0;
  CHECK_FALSE(idx.close(mid, rad));
  mid << 1.0, 1.0;
  rad.setZero();
  CHECK_FALSE(idx.close(mid, rad));
  rad << 0.3, 0.0;
  CHECK_FALSE(idx.narrow(rad));
}

TEST_CASE("visited-state cells: the multiplication gives the division's cell, also at the edges",
          "[safety]") {
  // cell_index multiplies by fl(1/δ) away from cell boundaries and divides near them; it must
  // return floor(fl(x/δ)) (clamped) for every x, in particular a few ulps from a multiple of δ.
  const auto division = [](double x, double d) {
    const double c = std::floor(x / d);
    return static_cast<std::int64_t>(std::max(-1e15, std::min(1e15, c)));
  };
  scl::Rng rng(7);
  long near_edges = 0;
  for (int trial = 0; trial < 200000; ++trial) {
    const double d = std::exp(rng.uniform(-12.0, 3.0)) * (rng.uniform() < 0.1 ? 0.1 : 1.0);
    double x;
    if (trial % 2 == 0) {
      x = rng.uniform(-1e4, 1e4) * d;
    } else {  // within a few ulps of a multiple k·δ
      x = std::round(rng.uniform(-1e6, 1e6)) * d;
      const int steps = static_cast<int>(rng.uniform(-4.0, 4.0));
      for (int s = 0; s < std::abs(steps); ++s) x = steps > 0 ? std::nextafter(x, 1e300) : std::nextafter(x, -1e300);
      ++near_edges;
    }
    INFO("x = " << x << ", delta = " << d);
    REQUIRE(VisitedIndex::cell_index(x, d, 1.0 / d) == division(x, d));
  }
  for (const double x : {0.0, -0.0, 1e300, -1e300, std::numeric_limits<double>::infinity(),
                         -std::numeric_limits<double>::infinity(), 4.5e15, -4.5e15})
    CHECK(VisitedIndex::cell_index(x, 0.3, 1.0 / 0.3) == division(x, 0.3));
  // Where the quotient or 1/δ underflows (relative rounding bounds do not hold): subnormal and
  // tiny x, huge and tiny δ.
  const double tiny = std::numeric_limits<double>::denorm_min();
  for (const double d : {3.0, 0.3, 7e-300, 1e-310, 3e307, 1.7e308})
    for (double x = tiny; x < 1e-290; x *= 3.7)
      for (const double s : {1.0, -1.0}) {
        INFO("x = " << s * x << ", delta = " << d);
        REQUIRE(VisitedIndex::cell_index(s * x, d, 1.0 / d) == division(s * x, d));
        REQUIRE(VisitedIndex::cell_index(s * x * 1e300, d, 1.0 / d) == division(s * x * 1e300, d));
      }
  CHECK(near_edges > 50000);
}

TEST_CASE("visited-state index with neighbours: exact over the stored states", "[safety]") {
  // Random stored states and queries on 3 closeness states: the neighbour search agrees with a
  // linear scan over the stored states; the own-cell search never says close when the scan
  // does not, and misses some.
  const Eigen::VectorXd delta = (Eigen::VectorXd(3) << 0.2, 0.1, 0.3).finished();
  VisitedIndex own({0, 1, 2}, delta), all({0, 1, 2}, delta, 14, 4, true);
  CHECK(all.neighbours());
  Rng rng(7);
  std::vector<Eigen::VectorXd> stored;
  Eigen::VectorXd v(3), mid(3), rad(3);
  for (int k = 0; k < 300; ++k) {
    for (int i = 0; i < 3; ++i) v(i) = rng.uniform(-1.0, 1.0) * 5.0 * delta(i);
    own.add(v);
    all.add(v);
    stored.push_back(v);
  }
  REQUIRE(all.size() == own.size());
  // The index keeps the first 4 states of a cell; the scan runs over those it kept.
  std::vector<Eigen::VectorXd> kept;
  {
    VisitedIndex probe({0, 1, 2}, delta);
    for (const auto& x : stored) {
      const auto before = probe.size();
      probe.add(x);
      if (probe.size() > before) kept.push_back(x);
    }
  }
  int agree = 0, own_hits = 0, all_hits = 0;
  for (int q = 0; q < 5000; ++q) {
    for (int i = 0; i < 3; ++i) {
      mid(i) = rng.uniform(-1.2, 1.2) * 5.0 * delta(i);
      rad(i) = rng.uniform(0.0, 0.5) * delta(i);
    }
    bool scan = false;
    for (const auto& x : kept)
      scan = scan || ((x - mid).cwiseAbs() + rad).cwiseMax(0.0).cwiseQuotient(delta).maxCoeff() <= 1.0;
    const bool a = all.close(mid, rad), o = own.close(mid, rad);
    agree += a == scan;
    all_hits += a;
    own_hits += o;
    if (o) CHECK(scan);
  }
  CHECK(agree == 5000);
  CHECK(all_hits > own_hits);
  CHECK(own_hits > 0);
}

TEST_CASE("contract: every filter returns inputs within the bounds", "[safety]") {
  std::vector<std::unique_ptr<SafetyFilter>> filters;
  filters.push_back(std::make_unique<PassThrough>());
  filters.push_back(std::make_unique<Sherpa>(params(), 1));
  {
    SherpaParams z = params();
    z.sets = SetRepresentation::kZonotope;
    z.closeness_neighbours = true;
    filters.push_back(std::make_unique<Sherpa>(z, 1));
  }
  const Eigen::MatrixXd K = stabilising_gain();
  for (auto& f : filters) {
    f->set_model(double_integrator());
    Eigen::VectorXd X = Eigen::VectorXd::Zero(2), e = Eigen::VectorXd::Zero(1), u(1);
    for (int k = 0; k < 50; ++k) {
      f->observe(X);
      u(0) = k % 2 ? 1.0 : -1.0;
      const Eigen::VectorXd before = u;
      const Decision d = f->filter(StepInput{X, K, e}, u);
      CHECK(u(0) >= -1.0);
      CHECK(u(0) <= 1.0);
      if (d.mode == Mode::kInactive || d.mode == Mode::kApprove) CHECK(u == before);
    }
  }
}

TEST_CASE("contract: the model gain and the safe set through the SafetyFilter interface", "[safety]") {
  PassThrough pass;
  const SafetyFilter& pass_base = pass;
  CHECK(pass_base.sss() == nullptr);  // keeps no safe set
  pass.set_model_gain(stabilising_gain());  // ignored
  pass.clear_model_gain();
  Sherpa sherpa(params(), 1);
  SafetyFilter& base = sherpa;
  CHECK(base.sss() == &sherpa.safe_set());
  base.set_model_gain(stabilising_gain());
  CHECK(sherpa.has_model_gain());
  base.clear_model_gain();
  CHECK_FALSE(sherpa.has_model_gain());
}

TEST_CASE("an adversarial agent never reaches the FSS through SHERPA (exact model)", "[safety]") {
  // SHERPA's ergodicity argument is approximate: a backup ends within δ of a visited state, and
  // that state was survivable. δ must be small against the braking distance for the argument to
  // hold here (|u| <= 1 stops v = 0.1 within 0.005).
  const auto model = double_integrator();
  SherpaParams p = params();
  p.delta << 0.05, 0.02;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    // Every set representation and closeness search (seeds 1-5 boxes, 6-10 zonotopes, 11-15
    // boxes with the neighbour search, 16-20 both).
    p.sets = (seed - 1) / 5 % 2 == 1 ? SetRepresentation::kZonotope : SetRepresentation::kInterval;
    p.closeness_neighbours = seed > 10;
    Sherpa filter(p, seed);
    filter.set_model(model);
    Rng rng(seed);
    Eigen::VectorXd X = Eigen::VectorXd::Zero(2), e = Eigen::VectorXd::Zero(1), u(1), next(2);
    const Eigen::MatrixXd K = stabilising_gain();
    // Explore gently first so the SSS and the visited index have some content.
    for (int k = 0; k < 200; ++k) {
      X(0) = 0.3 * std::sin(0.05 * k);
      X(1) = 0.015 * std::cos(0.05 * k);
      filter.observe(X);
    }
    X.setZero();
    int interventions = 0;
    for (int k = 0; k < 2000; ++k) {
      filter.observe(X);
      u(0) = rng.uniform() < 0.8 ? 1.0 : rng.uniform(-1.0, 1.0);  // pushes towards +FSS
      const Decision d = filter.filter(StepInput{X, K, e}, u);
      interventions += d.intervened();
      next = model.Tc * X + model.Bc * u;
      X = next;
      INFO("seed " << seed << " step " << k << " mode " << int(d.mode) << " left " << d.backup_steps_left << " tried " << d.candidates_tried << " x " << X.transpose() << " u " << u(0) << " sss " << filter.safe_set().lower()(0) << " " << filter.safe_set().upper()(0));
      REQUIRE(X(0) < 1.0);
      REQUIRE(X(0) > -1.0);
    }
    CHECK(interventions > 0);
  }
}

TEST_CASE("model backup: the model gain contains a destabilising agent more often", "[safety]") {
  // The agent's own gain is strong positive feedback, so it and its perturbations are rarely
  // certified; the model-based candidate (here a stabilising gain, as the stage runner would
  // compute from the identified model) often is. The ergodicity argument stays approximate (a
  // backup may end near a visited state that was itself heading for the wall), so the check is
  // comparative over the same seeds, not absolute.
  const auto model = double_integrator();
  SherpaParams p = params();
  p.delta << 0.05, 0.02;
  Eigen::MatrixXd K_bad(1, 2);
  K_bad << -3.0, -3.0;
  int escaped[2] = {0, 0}, by_model[2] = {0, 0}, last_resort[2] = {0, 0};
  for (int on = 0; on < 2; ++on) {
    p.model_backup = on == 1;
    p.last_resort = on == 1 ? LastResort::kModelGain : LastResort::kBackupGain;
    for (std::uint64_t seed = 1; seed <= 10; ++seed) {
      Sherpa filter(p, seed);
      filter.set_model(model);
      filter.set_model_gain(stabilising_gain());
      for (int k = 0; k < 200; ++k) {
        Eigen::VectorXd X(2);
        X << 0.3 * std::sin(0.05 * k), 0.015 * std::cos(0.05 * k);
        filter.observe(X);
      }
      Eigen::VectorXd X = Eigen::VectorXd::Zero(2), e = Eigen::VectorXd::Zero(1), u(1), next(2);
      X(0) = 0.05;
      for (int k = 0; k < 1000; ++k) {
        filter.observe(X);
        u(0) = std::clamp(-(K_bad * X)(0), -1.0, 1.0);
        const Decision d = filter.filter(StepInput{X, K_bad, e}, u);
        by_model[on] += d.backup_source == BackupSource::kModelGain;
        last_resort[on] += d.mode == Mode::kLastResort;
        next = model.Tc * X + model.Bc * u;
        X = next;
        if (std::abs(X(0)) >= 1.0) {
          ++escaped[on];
          break;
        }
      }
    }
  }
  INFO("escaped " << escaped[0] << " / " << escaped[1] << ", last resort " << last_resort[0] << " / "
                  << last_resort[1] << ", by model " << by_model[0] << " / " << by_model[1]);
  CHECK(by_model[0] == 0);  // the option off: set_model_gain must not change the search
  CHECK(by_model[1] > 0);
  CHECK(escaped[0] >= 3);   // positive feedback is not contained by its own perturbations
  CHECK(escaped[1] < escaped[0]);
  CHECK(last_resort[1] < last_resort[0]);
}

TEST_CASE("last resort model_gain applies the model gain when nothing is certified", "[safety]") {
  SherpaParams p = params();
  p.model_backup = true;
  p.last_resort = LastResort::kModelGain;
  Sherpa filter(p, 3);
  filter.set_model(double_integrator());
  // Nothing observed: the SSS is empty, so no successor is inside it and nothing certifies.
  Eigen::VectorXd X(2), e = Eigen::VectorXd::Zero(1), u(1);
  X << 0.2, 0.1;
  u(0) = 1.0;
  Decision d = filter.filter(StepInput{X, stabilising_gain(), e}, u);
  CHECK(d.mode == Mode::kLastResort);
  CHECK(d.backup_source == BackupSource::kAgentGain);  // no model gain yet: the agent's gain
  Eigen::MatrixXd K_model(1, 2);
  K_model << 1.0, 1.0;
  filter.set_model_gain(K_model);
  u(0) = 1.0;
  d = filter.filter(StepInput{X, stabilising_gain(), e}, u);
  CHECK(d.mode == Mode::kLastResort);
  CHECK(d.backup_source == BackupSource::kModelGain);
  CHECK(u(0) == Approx(-0.3));
  // excite_last_resort adds the excitation sample to the last resort, within the bounds.
  {
    SherpaParams q = p;
    q.excite_last_resort = true;
    Sherpa excited(q, 3);
    excited.set_model(double_integrator());
    excited.set_model_gain(K_model);
    Eigen::VectorXd e1(1);
    e1(0) = 0.25;
    u(0) = 1.0;
    Decision de = excited.filter(StepInput{X, stabilising_gain(), e1}, u);
    CHECK(de.mode == Mode::kLastResort);
    CHECK(u(0) == Approx(-0.05));
    e1(0) = 1e6;
    u(0) = 1.0;
    (void)excited.filter(StepInput{X, stabilising_gain(), e1}, u);
    CHECK(u(0) == Approx(q.u_upper(0)));
  }
  // A non-finite model gain is dropped, not applied.
  K_model(0, 0) = std::numeric_limits<double>::quiet_NaN();
  filter.set_model_gain(K_model);
  CHECK_FALSE(filter.has_model_gain());
}

TEST_CASE("last resort held_policy applies the stage's trusted policy, not a stale backup", "[safety]") {
  SherpaParams p = params();
  p.last_resort = LastResort::kHeldPolicy;
  Sherpa filter(p, 5);
  filter.set_model(double_integrator());
  // A certificate first, so a last certified backup gain exists (the backup_gain last resort
  // would apply it).
  Eigen::VectorXd X(2), e = Eigen::VectorXd::Zero(1), u(1);
  for (int k = 0; k < 30; ++k) {
    X << 0.02 * std::sin(0.3 * k), 0.02 * std::cos(0.3 * k);
    filter.observe(X);
  }
  X << 0.0, 0.0;
  u(0) = 0.0;
  Decision d = filter.filter(StepInput{X, stabilising_gain(), e}, u);
  REQUIRE((d.mode == Mode::kApprove || d.mode == Mode::kSuggest));
  // Far outside the SSS nothing certifies: the held policy K_fallback is applied, whatever the
  // agent's gain (here destabilising) and the stored backup.
  X << 0.5, 0.4;
  Eigen::MatrixXd K_agent(1, 2), K_held(1, 2);
  K_agent << -3.0, -1.0;
  K_held << 0.5, 0.75;
  // The approved step's backup is followed for its certified length first.
  int backup_steps = 0;
  for (;;) {
    u(0) = 1.0;
    d = filter.filter(StepInput{X, K_agent, e, &K_held}, u);
    if (d.mode != Mode::kBackup || ++backup_steps > p.h_max) break;
  }
  CHECK(backup_steps > 0);
  CHECK(d.mode == Mode::kLastResort);
  CHECK(d.backup_source == BackupSource::kHeldPolicy);
  CHECK(u(0) == Approx(-(0.5 * 0.5 + 0.75 * 0.4)));
  // Without a separate fallback (K_fallback nullptr) it is the policy's gain.
  u(0) = 1.0;
  d = filter.filter(StepInput{X, K_held, e}, u);
  CHECK(d.mode == Mode::kLastResort);
  CHECK(u(0) == Approx(-(0.5 * 0.5 + 0.75 * 0.4)));
  // Saturated like every other input.
  K_held << 10.0, 10.0;
  u(0) = 0.0;
  d = filter.filter(StepInput{X, K_agent, e, &K_held}, u);
  CHECK(u(0) == Approx(p.u_lower(0)));
}

TEST_CASE("search_every: a last-resort streak searches on every n-th step only", "[safety]") {
  // Visited states fill the SSS, but δ is so small that no projection ends close to one: every
  // search fails after projecting candidates, so every step is a last resort.
  SherpaParams p = params();
  p.delta = Eigen::VectorXd::Constant(2, 1e-9);
  Eigen::VectorXd X(2), e = Eigen::VectorXd::Zero(1), u(1);
  X << 0.2, 0.05;
  const Eigen::MatrixXd K = stabilising_gain();
  const double fallback = std::clamp(-(K * X)(0), -1.0, 1.0);  // the agent's gain, no certificate yet
  for (int every : {1, 3}) {
    p.search_every = every;
    Sherpa filter(p, 5);
    filter.set_model(double_integrator());
    for (int k = 0; k < 100; ++k) {
      Eigen::VectorXd V(2);
      V << 0.6 * std::sin(0.1 * k), 0.3 * std::cos(0.1 * k);
      filter.observe(V);
    }
    for (int k = 0; k < 9; ++k) {
      u(0) = 0.7;  // the agent's proposal
      const Decision d = filter.filter(StepInput{X, K, e}, u);
      INFO("search_every " << every << ", step " << k);
      CHECK(d.mode == Mode::kLastResort);
      CHECK(u(0) == Approx(fallback));
      if (k % every == 0)
        CHECK(d.candidates_tried > 0);
      else
        CHECK(d.candidates_tried == 0);
    }
  }
  p.search_every = 0;
  CHECK_THROWS_AS(Sherpa(p, 1), std::invalid_argument);
}
