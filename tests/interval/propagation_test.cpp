// scl::interval::Propagator (SPEC §6): enclosure of sampled true trajectories, exact hulls on small
// cases, point trajectories, closed-loop vs decoupled tightness, rounding, and no allocation.
//
// Allocation checks. The hot path (step, policy_input, project and what they call) is inline in
// propagation.hpp, so it is compiled in this translation unit. Eigen's heap guard works only where
// EIGEN_RUNTIME_NO_MALLOC is defined before Eigen is included and eigen_assert is active; Release
// builds define NDEBUG, which turns eigen_assert off, so this file defines its own eigen_assert
// (active in every build type, throwing EigenAssertion). The library's propagation.cpp (setup
// only) is compiled without the guard; the linker keeps this object's copies of Eigen's inline
// functions (the executable's objects precede the static library). Allocations through operator
// new are counted separately by the replacement below.
#define EIGEN_RUNTIME_NO_MALLOC
#include <stdexcept>
#include <string>

namespace scl_test {
struct EigenAssertion : std::logic_error {
  using std::logic_error::logic_error;
};
[[noreturn]] inline void eigen_assert_failed(const char* expr, const char* file, int line) {
  throw EigenAssertion(std::string(file) + ":" + std::to_string(line) + ": eigen_assert(" + expr +
                       ")");
}
}  // namespace scl_test
#define eigen_assert(x) \
  ((x) ? static_cast<void>(0) : ::scl_test::eigen_assert_failed(#x, __FILE__, __LINE__))

#include <Eigen/Dense>
#include <algorithm>
#include <catch2/catch.hpp>
#include <cfenv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <new>
#include <vector>

#include "common/rng.hpp"
#include "interval/propagation.hpp"

// ---- operator new counting: every replaceable (non-aligned) form, all on malloc/free ----
namespace {
long g_news = 0;
bool g_counting = false;
void* counted_alloc(std::size_t n) noexcept {
  if (g_counting) ++g_news;
  return std::malloc(n == 0 ? 1 : n);
}
}  // namespace
__attribute__((noinline)) void* operator new(std::size_t n) {
  if (void* p = counted_alloc(n)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void* operator new[](std::size_t n) {
  if (void* p = counted_alloc(n)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  return counted_alloc(n);
}
__attribute__((noinline)) void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  return counted_alloc(n);
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete[](void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
__attribute__((noinline)) void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using scl::interval::IntervalModel;
using scl::interval::Propagator;

namespace {

using Real = long double;  // reference arithmetic: 11 more mantissa bits than the enclosures

// One-step results agree with an exact hull up to the rounding inflation (relative ~1e-14 of the
// magnitudes |T||c| + ...), far below this.
constexpr double kHullTol = 1e-12;
// Point trajectories: the mid recursion is the nominal simulation with a different summation
// order, over 20 steps of a stable loop; the radius is only the rounding inflation.
constexpr double kPointTol = 1e-12;
constexpr int kHorizon = 20;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Makes Eigen's heap guard and the operator-new counter live in a scope.
class NoAllocation {
 public:
  NoAllocation() : before_(g_news) {
    g_counting = true;
    Eigen::internal::set_is_malloc_allowed(false);
  }
  ~NoAllocation() {
    Eigen::internal::set_is_malloc_allowed(true);
    g_counting = false;
  }
  long news() const { return g_news - before_; }

 private:
  long before_;
};

double uni(scl::Rng& rng, double lo, double hi) { return rng.uniform(lo, hi); }

MatrixXd normal_matrix(scl::Rng& rng, Index rows, Index cols, double std) {
  MatrixXd M(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) M(i, j) = rng.normal(0.0, std);
  return M;
}

// Radii: relative `rel` of the centre's typical entry size, a fraction `zeros` of entries zero.
MatrixXd radius_matrix(scl::Rng& rng, const MatrixXd& centre, double rel, double zeros) {
  const double typical = centre.cwiseAbs().mean() + 1e-3;
  MatrixXd R(centre.rows(), centre.cols());
  for (Index j = 0; j < R.cols(); ++j)
    for (Index i = 0; i < R.rows(); ++i)
      R(i, j) = rng.uniform() < zeros ? 0.0 : rel * typical * uni(rng, 0.0, 2.0);
  return R;
}

// A matrix with max row sum of |entries| = `norm` (so ρ(|A|) <= norm).
MatrixXd contraction(scl::Rng& rng, Index n, double norm) {
  MatrixXd A = normal_matrix(rng, n, n, 1.0);
  const double s = A.cwiseAbs().rowwise().sum().maxCoeff();
  return A * (norm / s);
}

struct Scenario {
  Index nx{0}, m{0};
  IntervalModel model;
  MatrixXd K;
  VectorXd e_mid, e_rad, x_mid, x_rad, u_lo, u_hi;
  bool saturating{false};
};

// nx = 4..8, m = 1..3; a nominal closed loop Tc − Bc K of Frobenius norm 0.5..1 (open loop
// generally not stable); uncertainty from none to 3 %; saturation none, symmetric or asymmetric
// at a fraction of the typical pre-saturation input, so it is active part of the time.
Scenario make_scenario(scl::Rng& rng, int index) {
  Scenario s;
  s.nx = 4 + index % 5;
  s.m = 1 + (index / 5) % 3;
  MatrixXd G = normal_matrix(rng, s.nx, s.nx, 1.0);
  const MatrixXd Acl = G * (uni(rng, 0.5, 1.0) / G.norm());
  s.model.Bc = normal_matrix(rng, s.nx, s.m, 0.5);
  s.K = normal_matrix(rng, s.m, s.nx, 0.4);
  s.model.Tc = Acl + s.model.Bc * s.K;
  const double rel[] = {0.0, 1e-3, 1e-2, 3e-2};
  const double r = rel[(index / 15) % 4];
  s.model.Tr = radius_matrix(rng, s.model.Tc, r, 0.3);
  s.model.Br = radius_matrix(rng, s.model.Bc, r, 0.3);
  s.x_mid = normal_matrix(rng, s.nx, 1, 1.0);
  s.x_rad = VectorXd(s.nx);
  for (Index i = 0; i < s.nx; ++i) s.x_rad(i) = rng.uniform() < 0.2 ? 0.0 : uni(rng, 0.0, 0.2);
  s.e_mid = rng.uniform() < 0.5 ? VectorXd::Zero(s.m) : VectorXd(normal_matrix(rng, s.m, 1, 0.1));
  s.e_rad = VectorXd(s.m);
  for (Index k = 0; k < s.m; ++k) s.e_rad(k) = rng.uniform() < 0.3 ? 0.0 : uni(rng, 0.0, 0.1);
  const double typical = (s.K * s.x_mid).cwiseAbs().maxCoeff() + 0.05;
  switch ((index / 60) % 3) {
    case 0:
      s.u_lo = VectorXd::Constant(s.m, -kInf);
      s.u_hi = VectorXd::Constant(s.m, kInf);
      break;
    case 1: {
      s.saturating = true;
      s.u_hi = VectorXd::Constant(s.m, uni(rng, 0.05, 0.6) * typical);
      s.u_lo = -s.u_hi;
      break;
    }
    default: {
      s.saturating = true;
      s.u_lo = VectorXd(s.m);
      s.u_hi = VectorXd(s.m);
      for (Index k = 0; k < s.m; ++k) {
        s.u_lo(k) = -uni(rng, 0.05, 1.0) * typical;
        s.u_hi(k) = uni(rng, 0.05, 1.0) * typical;
      }
    }
  }
  return s;
}

// A value in [mid ± rad]: a vertex with probability `vertex`, else uniform inside.
Real draw(scl::Rng& rng, double mid, double rad, double vertex) {
  const double xi =
      rng.uniform() < vertex ? (rng.uniform() < 0.5 ? -1.0 : 1.0) : uni(rng, -1.0, 1.0);
  return static_cast<Real>(mid) + static_cast<Real>(rad) * static_cast<Real>(xi);
}

// Tube of enclosures, column j = X_j.
struct Tube {
  MatrixXd mid, rad;
};

Tube closed_loop_tube(Propagator& prop, const Scenario& s) {
  Tube t{MatrixXd(s.nx, kHorizon + 1), MatrixXd(s.nx, kHorizon + 1)};
  const int done = prop.project(s.K, s.e_mid, s.e_rad, s.x_mid, s.x_rad, kHorizon,
                                [](int, const auto&, const auto&) { return true; });
  REQUIRE(done == kHorizon);
  for (int j = 0; j <= kHorizon; ++j) {
    t.mid.col(j) = prop.mid(j);
    t.rad.col(j) = prop.rad(j);
  }
  return t;
}

Tube zonotope_tube(Propagator& prop, const Scenario& s) {
  Tube t{MatrixXd(s.nx, kHorizon + 1), MatrixXd(s.nx, kHorizon + 1)};
  const int done = prop.project_zonotope(s.K, s.e_mid, s.e_rad, s.x_mid, s.x_rad, kHorizon,
                                         [](int, const auto&, const auto&) { return true; });
  REQUIRE(done == kHorizon);
  for (int j = 0; j <= kHorizon; ++j) {
    t.mid.col(j) = prop.mid(j);
    t.rad.col(j) = prop.rad(j);
  }
  return t;
}

Tube decoupled_tube(const Propagator& prop, const MatrixXd& K, const VectorXd& e_mid,
                    const VectorXd& e_rad, const VectorXd& x_mid, const VectorXd& x_rad) {
  const Index nx = x_mid.size(), m = e_mid.size();
  Tube t{MatrixXd(nx, kHorizon + 1), MatrixXd(nx, kHorizon + 1)};
  t.mid.col(0) = x_mid;
  t.rad.col(0) = x_rad;
  VectorXd um(m), ur(m), c(nx), r(nx), nc(nx), nr(nx);
  for (int j = 1; j <= kHorizon; ++j) {
    c = t.mid.col(j - 1);
    r = t.rad.col(j - 1);
    prop.policy_input(K, e_mid, e_rad, c, r, um, ur);
    prop.step(c, r, um, ur, nc, nr);
    t.mid.col(j) = nc;
    t.rad.col(j) = nr;
  }
  return t;
}

// Min and max of f over the vertices of the box [mid ± rad] (f multilinear: its range's hull).
void vertex_range(const std::vector<double>& mid, const std::vector<double>& rad,
                  const std::function<Real(const std::vector<Real>&)>& f, Real* lo, Real* hi) {
  const std::size_t n = mid.size();
  std::vector<Real> v(n);
  *lo = std::numeric_limits<Real>::infinity();
  *hi = -std::numeric_limits<Real>::infinity();
  for (std::uint64_t bits = 0; bits < (std::uint64_t{1} << n); ++bits) {
    for (std::size_t i = 0; i < n; ++i)
      v[i] =
          static_cast<Real>(mid[i]) + ((bits >> i) & 1U ? 1.0L : -1.0L) * static_cast<Real>(rad[i]);
    const Real y = f(v);
    *lo = std::min(*lo, y);
    *hi = std::max(*hi, y);
  }
}

}  // namespace

// The zonotope orders checked against sampled trajectories: 1 reduces at every step from the
// second on (nx + m new generators, nx kept), 4 keeps 4 nx and reduces later.
constexpr int kZonotopeOrders[] = {1, 4};
constexpr int kZonotopes = 2;

TEST_CASE("every sampled true trajectory stays in its enclosure", "[interval]") {
  constexpr int kScenarios = 500;
  constexpr int kSamples = 200;
  scl::Rng rng(20240611);
  long samples = 0, checks = 0, violations = 0, decoupled_violations = 0;
  long zonotope_violations[kZonotopes] = {0, 0};
  double zonotope_worst[kZonotopes] = {0.0, 0.0};  // as worst_ratio, for the zonotope hulls
  long zonotope_narrower = 0, zonotope_wider = 0;   // hull (order 4) vs box, per coordinate
  int reducing_scenarios = 0;                       // projections whose order-4 zonotope reduced
  double worst_ratio = 0.0;  // max |x − mid| / rad over all checks: 1 − the worst relative slack
  long sat_rows = 0, sat_total = 0;  // saturated true inputs in saturating scenarios
  int partial_scenarios = 0;  // saturating scenarios with saturation active 5..95 % of the time
  int rebuild_scenarios = 0;  // projections whose set L of unsaturated rows changed
  bool all_finite = true;
  for (int sc = 0; sc < kScenarios; ++sc) {
    const Scenario s = make_scenario(rng, sc);
    Propagator prop(s.nx, s.m, kHorizon);
    prop.set_model(s.model);
    prop.set_bounds(s.u_lo, s.u_hi);
    const Tube cl = closed_loop_tube(prop, s);
    if (prop.last_switches() > 1) ++rebuild_scenarios;
    const Tube dc = decoupled_tube(prop, s.K, s.e_mid, s.e_rad, s.x_mid, s.x_rad);
    Tube zn[kZonotopes];
    for (int z = 0; z < kZonotopes; ++z) {
      Propagator zprop(s.nx, s.m, kHorizon, kZonotopeOrders[z]);
      zprop.set_model(s.model);
      zprop.set_bounds(s.u_lo, s.u_hi);
      zn[z] = zonotope_tube(zprop, s);
      if (z == 1 && zprop.last_reductions() > 0) ++reducing_scenarios;
      all_finite = all_finite && zn[z].mid.allFinite() && zn[z].rad.allFinite();
      for (int j = 1; j <= kHorizon && z == 1; ++j)
        for (Index i = 0; i < s.nx; ++i) {
          if (zn[z].rad(i, j) < cl.rad(i, j)) ++zonotope_narrower;
          if (zn[z].rad(i, j) > cl.rad(i, j)) ++zonotope_wider;
        }
    }
    all_finite = all_finite && cl.mid.allFinite() && cl.rad.allFinite();
    long sat_here = 0, total_here = 0;
    // Plain row-major arrays: this loop is most of the test's time, also in Debug builds.
    const std::size_t nx = static_cast<std::size_t>(s.nx), m = static_cast<std::size_t>(s.m);
    const auto at = [](const MatrixXd& M, std::size_t i, std::size_t j) {
      return M(static_cast<Index>(i), static_cast<Index>(j));
    };
    std::vector<double> Tc(nx * nx), Tr(nx * nx), Bc(nx * m), Br(nx * m), K(m * nx);
    std::vector<Real> cl_mid(nx * (kHorizon + 1)), cl_rad(cl_mid.size()), dc_mid(cl_mid.size()),
        dc_rad(cl_mid.size());
    std::vector<Real> zn_mid[kZonotopes], zn_rad[kZonotopes];
    for (int z = 0; z < kZonotopes; ++z) {
      zn_mid[z].resize(cl_mid.size());
      zn_rad[z].resize(cl_mid.size());
    }
    for (std::size_t i = 0; i < nx; ++i) {
      for (std::size_t j = 0; j < nx; ++j)
        Tc[i * nx + j] = at(s.model.Tc, i, j), Tr[i * nx + j] = at(s.model.Tr, i, j);
      for (std::size_t k = 0; k < m; ++k)
        Bc[i * m + k] = at(s.model.Bc, i, k), Br[i * m + k] = at(s.model.Br, i, k);
      for (std::size_t j = 0; j <= static_cast<std::size_t>(kHorizon); ++j) {
        cl_mid[j * nx + i] = at(cl.mid, i, j), cl_rad[j * nx + i] = at(cl.rad, i, j);
        dc_mid[j * nx + i] = at(dc.mid, i, j), dc_rad[j * nx + i] = at(dc.rad, i, j);
        for (int z = 0; z < kZonotopes; ++z)
          zn_mid[z][j * nx + i] = at(zn[z].mid, i, j), zn_rad[z][j * nx + i] = at(zn[z].rad, i, j);
      }
    }
    for (std::size_t k = 0; k < m; ++k)
      for (std::size_t j = 0; j < nx; ++j) K[k * nx + j] = at(s.K, k, j);
    std::vector<Real> T(nx * nx), B(nx * m), x(nx), xn(nx), u(m);
    for (int smp = 0; smp < kSamples; ++smp) {
      const double vertex = smp % 4 == 0 ? 1.0 : (smp % 4 == 1 ? 0.0 : 0.5);
      for (std::size_t i = 0; i < nx * nx; ++i) T[i] = draw(rng, Tc[i], Tr[i], vertex);
      for (std::size_t i = 0; i < nx * m; ++i) B[i] = draw(rng, Bc[i], Br[i], vertex);
      for (std::size_t i = 0; i < nx; ++i)
        x[i] = draw(rng, s.x_mid(static_cast<Index>(i)), s.x_rad(static_cast<Index>(i)), vertex);
      for (int step = 1; step <= kHorizon; ++step) {
        for (std::size_t k = 0; k < m; ++k) {
          const auto kk = static_cast<Index>(k);
          Real v = draw(rng, s.e_mid(kk), s.e_rad(kk), vertex);
          for (std::size_t j = 0; j < nx; ++j) v -= static_cast<Real>(K[k * nx + j]) * x[j];
          const Real lo = s.u_lo(kk), hi = s.u_hi(kk);
          if (v < lo || v > hi) ++sat_here;
          ++total_here;
          u[k] = std::min(std::max(v, lo), hi);
        }
        for (std::size_t i = 0; i < nx; ++i) {
          Real acc = 0.0L;
          for (std::size_t j = 0; j < nx; ++j) acc += T[i * nx + j] * x[j];
          for (std::size_t k = 0; k < m; ++k) acc += B[i * m + k] * u[k];
          xn[i] = acc;
        }
        x.swap(xn);
        const std::size_t col = static_cast<std::size_t>(step) * nx;
        for (std::size_t i = 0; i < nx; ++i) {
          const Real dev = std::abs(x[i] - cl_mid[col + i]);
          const Real rad = cl_rad[col + i];
          ++checks;
          if (!(dev <= rad)) ++violations;
          if (rad > 0) worst_ratio = std::max(worst_ratio, static_cast<double>(dev / rad));
          if (!(std::abs(x[i] - dc_mid[col + i]) <= dc_rad[col + i])) ++decoupled_violations;
          for (int z = 0; z < kZonotopes; ++z) {
            const Real zdev = std::abs(x[i] - zn_mid[z][col + i]), zrad = zn_rad[z][col + i];
            if (!(zdev <= zrad)) ++zonotope_violations[z];
            if (zrad > 0)
              zonotope_worst[z] = std::max(zonotope_worst[z], static_cast<double>(zdev / zrad));
          }
        }
      }
      ++samples;
    }
    if (s.saturating) {
      sat_rows += sat_here;
      sat_total += total_here;
      const double f = static_cast<double>(sat_here) / static_cast<double>(total_here);
      if (f > 0.05 && f < 0.95) ++partial_scenarios;
    }
  }
  INFO("samples " << samples << ", checks " << checks << ", worst |x - mid| / rad " << worst_ratio
                  << ", saturated inputs " << sat_rows << " / " << sat_total
                  << ", partial scenarios " << partial_scenarios << ", scenarios with L changes "
                  << rebuild_scenarios);
  INFO("zonotope order 1: worst |x - mid| / rad " << zonotope_worst[0] << "; order 4: "
                                                  << zonotope_worst[1] << ", narrower than the box "
                                                  << zonotope_narrower << ", wider "
                                                  << zonotope_wider << " coordinate-steps");
  CHECK(samples >= 100000);
  CHECK(violations == 0);
  CHECK(decoupled_violations == 0);
  for (int z = 0; z < kZonotopes; ++z) {
    CHECK(zonotope_violations[z] == 0);
    CHECK(zonotope_worst[z] <= 1.0);
    // The hull is reached by some coordinate of some sample (not a loose bound everywhere);
    // looser than the box's 0.9 because the boxed model uncertainty is not reached by a fixed T.
    CHECK(zonotope_worst[z] > 0.5);
  }
  CHECK(reducing_scenarios >= 100);
  CHECK(zonotope_narrower > 10 * zonotope_wider);
  CHECK(all_finite);
  CHECK(worst_ratio <= 1.0);
  CHECK(worst_ratio > 0.9);  // vertex samples come close to the exact enclosure boundary
  CHECK(partial_scenarios >= 50);
  CHECK(rebuild_scenarios >= 20);
  CHECK(sat_rows > sat_total / 10);
  CHECK(sat_rows < sat_total * 9 / 10);
  if (std::getenv("SCL_TEST_VERBOSE") != nullptr) {
    WARN("zonotope order 1: worst |x - mid| / rad " << zonotope_worst[0] << "; order 4: "
                                                    << zonotope_worst[1] << ", narrower than the box "
                                                    << zonotope_narrower << ", wider "
                                                    << zonotope_wider << " coordinate-steps");
    WARN("samples " << samples << ", checks " << checks << ", worst |x - mid| / rad " << worst_ratio
                    << " (min relative slack " << 1.0 - worst_ratio << "), saturated inputs "
                    << sat_rows << " / " << sat_total << ", partial scenarios " << partial_scenarios
                    << ", scenarios with L changes " << rebuild_scenarios);
  }
}

TEST_CASE("one-step enclosures are the exact hull up to the midpoint-radius product excess",
          "[interval]") {
  // For one product of intervals [a ± ra][b ± rb] the midpoint-radius form overestimates the hull
  // radius by at most ra rb, and not at all when ra rb = 0; a row of T X + B u is a sum of
  // independent products. So hull <= rad <= hull + Σ Tr r + Σ Br u_rad, with equality when no
  // entry has both an uncertain coefficient and an uncertain factor.
  scl::Rng rng(7);
  constexpr Index nx = 3, m = 2;
  int exact_cases = 0;
  for (int trial = 0; trial < 300; ++trial) {
    IntervalModel model{normal_matrix(rng, nx, nx, 1.0), MatrixXd::Zero(nx, nx),
                        normal_matrix(rng, nx, m, 1.0), MatrixXd::Zero(nx, m)};
    const bool exact = trial % 2 == 0;
    VectorXd c = normal_matrix(rng, nx, 1, 1.0), r(nx), um = normal_matrix(rng, m, 1, 1.0), ur(m);
    for (Index j = 0; j < nx; ++j) {
      r(j) = rng.uniform() < 0.5 ? 0.0 : uni(rng, 0.0, 0.5);
      for (Index i = 0; i < nx; ++i)
        model.Tr(i, j) = (exact && r(j) > 0.0) || rng.uniform() < 0.2 ? 0.0 : uni(rng, 0.0, 0.3);
    }
    for (Index k = 0; k < m; ++k) {
      ur(k) = rng.uniform() < 0.5 ? 0.0 : uni(rng, 0.0, 0.5);
      for (Index i = 0; i < nx; ++i)
        model.Br(i, k) = (exact && ur(k) > 0.0) || rng.uniform() < 0.2 ? 0.0 : uni(rng, 0.0, 0.3);
    }
    Propagator prop(nx, m, 1);
    prop.set_model(model);
    VectorXd mid(nx), rad(nx);
    prop.step(c, r, um, ur, mid, rad);
    for (Index i = 0; i < nx; ++i) {
      // Parameters: T(i, :), x, B(i, :), u.
      std::vector<double> pm, pr;
      for (Index j = 0; j < nx; ++j) pm.push_back(model.Tc(i, j)), pr.push_back(model.Tr(i, j));
      for (Index j = 0; j < nx; ++j) pm.push_back(c(j)), pr.push_back(r(j));
      for (Index k = 0; k < m; ++k) pm.push_back(model.Bc(i, k)), pr.push_back(model.Br(i, k));
      for (Index k = 0; k < m; ++k) pm.push_back(um(k)), pr.push_back(ur(k));
      Real lo, hi;
      vertex_range(
          pm, pr,
          [&](const std::vector<Real>& v) {
            Real y = 0.0L;
            for (Index j = 0; j < nx; ++j) y += v[j] * v[nx + j];
            for (Index k = 0; k < m; ++k) y += v[2 * nx + k] * v[2 * nx + m + k];
            return y;
          },
          &lo, &hi);
      const double hull_mid = static_cast<double>((lo + hi) / 2),
                   hull_rad = static_cast<double>((hi - lo) / 2);
      double excess = 0.0, scale = 1.0;
      for (Index j = 0; j < nx; ++j) {
        excess += model.Tr(i, j) * r(j);
        scale += (std::abs(model.Tc(i, j)) + model.Tr(i, j)) * (std::abs(c(j)) + r(j));
      }
      for (Index k = 0; k < m; ++k) {
        excess += model.Br(i, k) * ur(k);
        scale += (std::abs(model.Bc(i, k)) + model.Br(i, k)) * (std::abs(um(k)) + ur(k));
      }
      CHECK(static_cast<Real>(mid(i)) - static_cast<Real>(rad(i)) <= lo);  // sound
      CHECK(static_cast<Real>(mid(i)) + static_cast<Real>(rad(i)) >= hi);
      CHECK(rad(i) <= hull_rad + excess + kHullTol * scale);
      if (exact) {
        CHECK(std::abs(rad(i) - hull_rad) <= kHullTol * scale);
        CHECK(std::abs(mid(i) - hull_mid) <= kHullTol * scale);
        ++exact_cases;
      }
    }
  }
  CHECK(exact_cases == 150 * nx);
}

TEST_CASE("the closed-loop step is the exact hull where the image is linear", "[interval]") {
  scl::Rng rng(11);
  constexpr Index nx = 3, m = 2;
  for (int trial = 0; trial < 200; ++trial) {
    const MatrixXd Tc = normal_matrix(rng, nx, nx, 1.0), Bc = normal_matrix(rng, nx, m, 1.0);
    const MatrixXd K = normal_matrix(rng, m, nx, 1.0);
    const VectorXd c = normal_matrix(rng, nx, 1, 1.0), em = normal_matrix(rng, m, 1, 0.3);
    Propagator prop(nx, m, 1);
    if (trial % 2 == 0) {
      // Exact model, interval state and excitation: X1 = (Tc − Bc K) X + Bc e, linear in (X, e).
      VectorXd r(nx), er(m);
      for (Index j = 0; j < nx; ++j) r(j) = uni(rng, 0.0, 0.5);
      for (Index k = 0; k < m; ++k) er(k) = uni(rng, 0.0, 0.3);
      prop.set_model({Tc, MatrixXd::Zero(nx, nx), Bc, MatrixXd::Zero(nx, m)});
      prop.project(K, em, er, c, r, 1, [](int, const auto&, const auto&) { return true; });
      const MatrixXd Mc = Tc - Bc * K;
      for (Index i = 0; i < nx; ++i) {
        std::vector<double> pm, pr;
        for (Index j = 0; j < nx; ++j) pm.push_back(c(j)), pr.push_back(r(j));
        for (Index k = 0; k < m; ++k) pm.push_back(em(k)), pr.push_back(er(k));
        Real lo, hi;
        vertex_range(
            pm, pr,
            [&](const std::vector<Real>& v) {
              Real y = 0.0L;
              for (Index k = 0; k < m; ++k) {
                Real uk = v[nx + k];
                for (Index j = 0; j < nx; ++j) uk -= static_cast<Real>(K(k, j)) * v[j];
                y += static_cast<Real>(Bc(i, k)) * uk;
              }
              for (Index j = 0; j < nx; ++j) y += static_cast<Real>(Tc(i, j)) * v[j];
              return y;
            },
            &lo, &hi);
        const double scale =
            1.0 + (Tc.cwiseAbs() * (c.cwiseAbs() + r))(i) +
            (Bc.cwiseAbs() * (K.cwiseAbs() * (c.cwiseAbs() + r) + em.cwiseAbs() + er))(i);
        CHECK(std::abs(prop.rad(1)(i) - static_cast<double>((hi - lo) / 2)) <= kHullTol * scale);
        CHECK(std::abs(prop.mid(1)(i) - static_cast<double>((hi + lo) / 2)) <= kHullTol * scale);
        CHECK(std::abs(prop.rad(1)(i) - (Mc.cwiseAbs() * r + Bc.cwiseAbs() * er)(i)) <=
              kHullTol * scale);
      }
    } else {
      // Interval model, point state, no excitation radius: X1 = T c + B (em − K c).
      const MatrixXd Tr = radius_matrix(rng, Tc, 0.1, 0.2), Br = radius_matrix(rng, Bc, 0.1, 0.2);
      prop.set_model({Tc, Tr, Bc, Br});
      const VectorXd zero_x = VectorXd::Zero(nx), zero_e = VectorXd::Zero(m);
      prop.project(K, em, zero_e, c, zero_x, 1, [](int, const auto&, const auto&) { return true; });
      const VectorXd p = em - K * c;
      for (Index i = 0; i < nx; ++i) {
        std::vector<double> pm, pr;
        for (Index j = 0; j < nx; ++j) pm.push_back(Tc(i, j)), pr.push_back(Tr(i, j));
        for (Index k = 0; k < m; ++k) pm.push_back(Bc(i, k)), pr.push_back(Br(i, k));
        Real lo, hi;
        vertex_range(
            pm, pr,
            [&](const std::vector<Real>& v) {
              Real y = 0.0L;
              for (Index j = 0; j < nx; ++j) y += v[j] * static_cast<Real>(c(j));
              for (Index k = 0; k < m; ++k) {
                Real pk = em(k);
                for (Index j = 0; j < nx; ++j)
                  pk -= static_cast<Real>(K(k, j)) * static_cast<Real>(c(j));
                y += v[nx + k] * pk;
              }
              return y;
            },
            &lo, &hi);
        const double scale =
            1.0 + ((Tc.cwiseAbs() + Tr) * c.cwiseAbs())(i) +
            ((Bc.cwiseAbs() + Br) * (K.cwiseAbs() * c.cwiseAbs() + em.cwiseAbs()))(i);
        CHECK(std::abs(prop.rad(1)(i) - static_cast<double>((hi - lo) / 2)) <= kHullTol * scale);
        CHECK(std::abs(prop.mid(1)(i) - static_cast<double>((hi + lo) / 2)) <= kHullTol * scale);
        CHECK(std::abs(prop.rad(1)(i) - (Tr * c.cwiseAbs() + Br * p.cwiseAbs())(i)) <=
              kHullTol * scale);
      }
    }
  }
}

TEST_CASE("zero radii give the point trajectory", "[interval]") {
  // Unsaturated: the whole 20-step projection of a point is the nominal simulation. Saturated:
  // while an input sits at its bound the (tiny) inflation radius grows with the open loop |Tc|,
  // as a genuine uncertainty would, so there each step is checked from the nominal state.
  scl::Rng rng(3);
  int saturated_steps = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const Index nx = 2 + trial % 6, m = 1 + trial % 3;
    const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
    const MatrixXd Tc = contraction(rng, nx, 0.9) + Bc * K;
    const VectorXd x0 = normal_matrix(rng, nx, 1, 1.0), em = normal_matrix(rng, m, 1, 0.05);
    const bool saturate = trial % 2 == 1;
    const double bound = saturate ? 0.5 * (K * x0).cwiseAbs().maxCoeff() + 1e-3 : kInf;
    Propagator prop(nx, m, kHorizon);
    prop.set_model({Tc, MatrixXd::Zero(nx, nx), Bc, MatrixXd::Zero(nx, m)});
    prop.set_bounds(VectorXd::Constant(m, -bound), VectorXd::Constant(m, bound));
    const VectorXd zx = VectorXd::Zero(nx), ze = VectorXd::Zero(m);
    const auto all = [](int, const auto&, const auto&) { return true; };
    Tube tube{MatrixXd(nx, kHorizon + 1), MatrixXd(nx, kHorizon + 1)};
    prop.project(K, em, ze, x0, zx, kHorizon, all);
    for (int j = 0; j <= kHorizon; ++j)
      tube.mid.col(j) = prop.mid(j), tube.rad.col(j) = prop.rad(j);
    Propagator zprop(nx, m, kHorizon, 1);
    zprop.set_model(prop.model());
    zprop.set_bounds(prop.u_lo(), prop.u_hi());
    Tube ztube{MatrixXd(nx, kHorizon + 1), MatrixXd(nx, kHorizon + 1)};
    zprop.project_zonotope(K, em, ze, x0, zx, kHorizon, all);
    for (int j = 0; j <= kHorizon; ++j)
      ztube.mid.col(j) = zprop.mid(j), ztube.rad.col(j) = zprop.rad(j);
    VectorXd x = x0, u(m), mid(nx), rad(nx);
    for (int j = 1; j <= kHorizon; ++j) {
      u = (em - K * x).cwiseMax(-bound).cwiseMin(bound);
      if ((u.array().abs() == bound).any()) ++saturated_steps;
      const VectorXd xn = Tc * x + Bc * u;
      const double scale = 1.0 + xn.cwiseAbs().maxCoeff() + x.cwiseAbs().maxCoeff();
      // step() with a point input is the plain model step.
      prop.step(x, zx, u, ze, mid, rad);
      CHECK((mid - xn).cwiseAbs().maxCoeff() <= kPointTol * scale);
      CHECK(rad.maxCoeff() <= kPointTol * scale);
      CHECK(rad.minCoeff() > 0.0);  // the rounding inflation is never zero
      if (saturate) {
        prop.project(K, em, ze, x, zx, 1, all);
        CHECK((prop.mid(1) - xn).cwiseAbs().maxCoeff() <= kPointTol * scale);
        CHECK(prop.rad(1).maxCoeff() <= kPointTol * scale);
      } else {
        CHECK((tube.mid.col(j) - xn).cwiseAbs().maxCoeff() <= kPointTol * scale);
        CHECK(tube.rad.col(j).maxCoeff() <= kPointTol * scale);
        CHECK((ztube.mid.col(j) - xn).cwiseAbs().maxCoeff() <= kPointTol * scale);
        CHECK(ztube.rad.col(j).maxCoeff() <= kPointTol * scale);
      }
      x = xn;
    }
  }
  CHECK(saturated_steps > 50);
}

TEST_CASE("the closed-loop form stays bounded where the decoupled one explodes", "[interval]") {
  scl::Rng rng(5);
  constexpr Index nx = 4, m = 2;
  int cases = 0;
  for (int trial = 0; trial < 20; ++trial) {
    // A contractive nominal closed loop (ρ(|Tc − Bc K|) <= 0.8) with a strong gain, so that
    // ‖ |Tc| + |Bc||K| ‖ > 1: the decoupled radius grows like that matrix's powers.
    const MatrixXd Bc = normal_matrix(rng, nx, m, 1.0), K = normal_matrix(rng, m, nx, 1.5);
    const MatrixXd Tc = contraction(rng, nx, 0.8) + Bc * K;
    const MatrixXd Tr = radius_matrix(rng, Tc, 1e-4, 0.0), Br = radius_matrix(rng, Bc, 1e-4, 0.0);
    const VectorXd c = normal_matrix(rng, nx, 1, 1.0), r = VectorXd::Constant(nx, 1e-2);
    const VectorXd em = VectorXd::Zero(m), er = VectorXd::Constant(m, 1e-3);
    Propagator prop(nx, m, kHorizon);
    prop.set_model({Tc, Tr, Bc, Br});
    const Eigen::MatrixXd growth = Tc.cwiseAbs() + Bc.cwiseAbs() * K.cwiseAbs();
    if (growth.eigenvalues().cwiseAbs().maxCoeff() < 1.5) continue;
    ++cases;
    prop.project(K, em, er, c, r, kHorizon, [](int, const auto&, const auto&) { return true; });
    const Tube dc = decoupled_tube(prop, K, em, er, c, r);
    for (int j = 1; j <= kHorizon; ++j) {
      // Same mids (no saturation); radius never larger, up to the rounding inflation.
      CHECK((prop.mid(j) - dc.mid.col(j)).cwiseAbs().maxCoeff() <=
            1e-9 * (1.0 + dc.rad.col(j).maxCoeff()));
      CHECK(((prop.rad(j) - dc.rad.col(j)).array() <= 1e-9 * dc.rad.col(j).array()).all());
    }
    CHECK(prop.rad(kHorizon).maxCoeff() < r.maxCoeff());
    CHECK(dc.rad.col(kHorizon).maxCoeff() > 1e3 * r.maxCoeff());
  }
  CHECK(cases >= 10);
}

TEST_CASE("the zonotope hull is never wider than the box where it should be tighter",
          "[interval]") {
  // Without saturation both use the same closed loop and centre, and the zonotope's hull is
  // |Mĉ G| 1 + |Mĉ| b + ... against the box's |Mĉ| r + ...: never wider, up to the rounding
  // margins, which the two take in different places (relative ~γ; named below).
  constexpr double kMarginTol = 1e-12;
  scl::Rng rng(20240611);
  int compared = 0;
  long steps = 0, narrower = 0;
  double worst_excess = 0.0;  // max (zonotope − box) / box over coordinates and steps
  for (int sc = 0; sc < 180; ++sc) {
    const Scenario s = make_scenario(rng, sc);  // scenarios 0..59 do not saturate
    if (s.saturating) continue;
    ++compared;
    Propagator prop(s.nx, s.m, kHorizon, 2);
    prop.set_model(s.model);
    const Tube box = closed_loop_tube(prop, s);
    const Tube zon = zonotope_tube(prop, s);
    for (int j = 1; j <= kHorizon; ++j) {
      CHECK(((zon.mid.col(j) - box.mid.col(j)).array() == 0.0).all());  // the same centre
      for (Index i = 0; i < s.nx; ++i) {
        const double zr = zon.rad(i, j), br = box.rad(i, j);
        worst_excess = std::max(worst_excess, (zr - br) / br);
        ++steps;
        if (zr < br) ++narrower;
      }
    }
  }
  INFO("scenarios " << compared << ", worst relative excess " << worst_excess << ", narrower in "
                    << narrower << " of " << steps << " coordinate-steps");
  CHECK(compared == 60);
  CHECK(worst_excess <= kMarginTol);
  CHECK(narrower > steps / 2);

  // Where the closed loop rotates (2x2 blocks ρ R(θ), coupled), |Mc| has row sums up to
  // ρ (|cos θ| + |sin θ|) > 1: the boxes grow while the true sets contract (wrapping). The
  // zonotopes, even at order 1, follow the contraction.
  constexpr int kLong = 60;
  constexpr Index nx = 6, m = 2;
  for (int trial = 0; trial < 10; ++trial) {
    MatrixXd Mc = MatrixXd::Zero(nx, nx);
    for (Index b = 0; b < nx; b += 2) {
      const double th = uni(rng, 0.4, 1.2), rho = uni(rng, 0.9, 0.97);
      Mc.block(b, b, 2, 2) << rho * std::cos(th), rho * std::sin(th), -rho * std::sin(th),
          rho * std::cos(th);
    }
    Mc += normal_matrix(rng, nx, nx, 0.01);
    const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.4);
    const MatrixXd Tc = Mc + Bc * K;
    const IntervalModel model{Tc, radius_matrix(rng, Tc, 1e-4, 0.0), Bc,
                              radius_matrix(rng, Bc, 1e-4, 0.0)};
    const VectorXd c = normal_matrix(rng, nx, 1, 1.0), r = VectorXd::Constant(nx, 0.05);
    const VectorXd em = VectorXd::Zero(m), er = VectorXd::Constant(m, 1e-3);
    double final_ratio[3] = {0.0, 0.0, 0.0};
    int o = 0;
    for (int order : {1, 2, 4}) {
      Propagator prop(nx, m, kLong, order);
      prop.set_model(model);
      const auto all = [](int, const auto&, const auto&) { return true; };
      prop.project(K, em, er, c, r, kLong, all);
      MatrixXd box(nx, kLong + 1);
      for (int j = 0; j <= kLong; ++j) box.col(j) = prop.rad(j);
      prop.project_zonotope(K, em, er, c, r, kLong, all);
      CHECK(prop.last_generators() <= prop.max_generators());
      CHECK(prop.last_reductions() >= kLong - order);  // from step order (see below)
      for (int j = 1; j <= kLong; ++j)
        CHECK((prop.rad(j).array() <= box.col(j).array() * (1.0 + kMarginTol)).all());
      final_ratio[o++] = prop.rad(kLong).maxCoeff() / box.col(kLong).maxCoeff();
      CHECK(box.col(kLong).maxCoeff() > 1e4 * r.maxCoeff());  // the boxes wrap and explode
      // Measured (seed above): order 1 ends at 0.16..1.1, order 2 at 0.04..0.2, order 4 at
      // 0.026..0.084, from 0.05; the boxed part still wraps, less so with more generators.
      if (order >= 2) CHECK(prop.rad(kLong).maxCoeff() < 5.0 * r.maxCoeff());
    }
    INFO("hull / box at step " << kLong << ": order 1 " << final_ratio[0] << ", 2 "
                               << final_ratio[1] << ", 4 " << final_ratio[2]);
    CHECK(final_ratio[0] < 1e-3);
    CHECK(final_ratio[1] <= final_ratio[0] * (1.0 + kMarginTol));
    CHECK(final_ratio[2] <= final_ratio[1] * (1.0 + kMarginTol));
  }
}

TEST_CASE("project_zonotope: visits, early stop, generator bound, bad input", "[interval]") {
  scl::Rng rng(13);
  constexpr Index nx = 4, m = 2;
  const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
  const MatrixXd Tc = contraction(rng, nx, 0.7) + Bc * K;
  Propagator prop(nx, m, 30, 3);
  CHECK(prop.zonotope_order() == 3);
  CHECK(prop.max_generators() == 12);
  prop.set_model({Tc, radius_matrix(rng, Tc, 1e-3, 0.0), Bc, radius_matrix(rng, Bc, 1e-3, 0.0)});
  const VectorXd c = normal_matrix(rng, nx, 1, 1.0), r = VectorXd::Constant(nx, 0.01);
  const VectorXd em = VectorXd::Zero(m), er = VectorXd::Constant(m, 0.01);
  std::vector<int> seen;
  const int done = prop.project_zonotope(
      K, em, er, c, r, 30,
      [&](int j, const Eigen::Ref<const VectorXd>& mid, const Eigen::Ref<const VectorXd>& rad) {
        seen.push_back(j);
        CHECK(mid.size() == nx);
        CHECK((rad.array() > 0.0).all());
        return j < 7;
      });
  CHECK(done == 7);
  CHECK(seen == std::vector<int>{1, 2, 3, 4, 5, 6, 7});
  CHECK(prop.mid(0) == c);
  CHECK(prop.rad(0) == r);
  // 4 + 2 generators a step (the mapped box part and the excitation), 12 kept: the first
  // reduction at step 2 (6 after step 1, 6 + 4 + 2 = 12 after step 2, 18 > 12 at step 3).
  prop.project_zonotope(K, em, er, c, r, 2, [](int, const auto&, const auto&) {});
  CHECK(prop.last_generators() == 12);
  CHECK(prop.last_reductions() == 0);
  prop.project_zonotope(K, em, er, c, r, 30, [](int, const auto&, const auto&) {});
  CHECK(prop.last_generators() == 12);
  CHECK(prop.last_reductions() == 28);
  CHECK(prop.project_zonotope(K, em, er, c, r, 0, [](int, const auto&, const auto&) {}) == 0);
  // Bad input, as project(); no workspace without an order.
  const auto visit = [](int, const auto&, const auto&) { return true; };
  CHECK_THROWS_AS(prop.project_zonotope(K, em, er, c, r, 31, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project_zonotope(K, em, -er, c, r, 3, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project_zonotope(K, em, er, c, -r, 3, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project_zonotope(MatrixXd::Zero(2, 2), em, er, c, r, 3, visit),
                  std::invalid_argument);
  CHECK_THROWS_AS(Propagator(nx, m, 30, -1), std::invalid_argument);
  Propagator plain(nx, m, 30);
  plain.set_model(prop.model());
  CHECK_THROWS_AS(plain.project_zonotope(K, em, er, c, r, 3, visit), std::logic_error);
}

TEST_CASE("the rounding inflation covers cancellation in the centre", "[interval]") {
  // T = [1 1 1] (exact), X = (1e16, 1, −1e16) (a point): fl(T X) = 0 or 2, the true value is 1.
  // The real-arithmetic radius is 0; the inflation covers the rounding error.
  Propagator prop(3, 1, 1);
  MatrixXd Tc = MatrixXd::Zero(3, 3);
  Tc.row(0).setOnes();
  prop.set_model({Tc, MatrixXd::Zero(3, 3), MatrixXd::Zero(3, 1), MatrixXd::Zero(3, 1)});
  VectorXd x(3), zx = VectorXd::Zero(3), mid(3), rad(3);
  x << 1e16, 1.0, -1e16;
  const VectorXd u = VectorXd::Zero(1);
  prop.step(x, zx, u, u, mid, rad);
  const Real exact = (static_cast<Real>(x(0)) + static_cast<Real>(x(1))) + static_cast<Real>(x(2));
  REQUIRE(exact == 1.0L);
  CHECK(mid(0) != 1.0);  // the rounded centre is off by one
  CHECK(std::abs(exact - static_cast<Real>(mid(0))) <= static_cast<Real>(rad(0)));
  CHECK(rad(0) < 1e4);  // ~8γ·2e16
  // A row with zero coefficients gets only the underflow term η k (1 + ‖|c| + r‖₁ + …).
  CHECK(rad(1) > 0.0);
  CHECK(rad(1) < 1e-280);
  // The zonotope's box part covers it likewise (the policy K = 0: one closed-loop step).
  Propagator zprop(3, 1, 1, 1);
  zprop.set_model(prop.model());
  zprop.project_zonotope(MatrixXd::Zero(1, 3), u, u, x, zx, 1,
                         [](int, const auto&, const auto&) {});
  CHECK(zprop.mid(1)(0) == mid(0));
  CHECK(std::abs(exact - static_cast<Real>(zprop.mid(1)(0))) <= static_cast<Real>(zprop.rad(1)(0)));
  CHECK(zprop.rad(1)(0) < 1e4);
}

TEST_CASE("next_up and next_down are std::nextafter towards ±inf", "[interval]") {
  // Special values, then random bit patterns (every exponent, both signs, subnormals, NaNs).
  const auto bits = [](double v) {
    std::uint64_t b;
    std::memcpy(&b, &v, sizeof b);
    return b;
  };
  long mismatches = 0, checked = 0;
  const auto check = [&](double x) {
    const double up = scl::interval::next_up(x), down = scl::interval::next_down(x);
    const double up_ref = std::nextafter(x, std::numeric_limits<double>::infinity());
    const double down_ref = std::nextafter(x, -std::numeric_limits<double>::infinity());
    if (std::isnan(x)) {
      if (!std::isnan(up) || !std::isnan(down)) ++mismatches;
    } else if (bits(up) != bits(up_ref) || bits(down) != bits(down_ref)) {
      ++mismatches;
    }
    ++checked;
  };
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  using Limits = std::numeric_limits<double>;
  for (const double x : {0.0, 1.0, Limits::max(), Limits::min(), Limits::denorm_min(), kInfinity,
                         Limits::quiet_NaN(), 0x1p-1022 - 0x1p-1074}) {
    check(x);
    check(-x);
  }
  scl::Rng rng(41);
  for (int i = 0; i < 1000000; ++i) {
    const std::uint64_t b = rng.next_u64();
    double x;
    std::memcpy(&x, &b, sizeof x);
    check(x);
  }
  CHECK(checked == 1000016);
  CHECK(mismatches == 0);
}

TEST_CASE("rigorous ends and box inclusion", "[interval]") {
  using scl::interval::box_inside;
  CHECK(1.0 - 1e-17 == 1.0);  // the naive lower end rounds back inside
  CHECK(scl::interval::inf(1.0, 1e-17) < 1.0);
  CHECK(scl::interval::sup(1.0, 1e-17) > 1.0);
  VectorXd mid(1), rad(1), lo(1), hi(1);
  mid << 1.0;
  rad << 1e-17;
  lo << 1.0;
  hi << 2.0;
  CHECK_FALSE(box_inside(mid, rad, lo, hi));
  lo << 0.5;
  CHECK(box_inside(mid, rad, lo, hi));
  rad << std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(box_inside(mid, rad, lo, hi));
}

TEST_CASE("project: visits, early stop, caching of the closed loop", "[interval]") {
  scl::Rng rng(13);
  constexpr Index nx = 4, m = 2;
  const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
  const MatrixXd Tc = contraction(rng, nx, 0.7) + Bc * K;
  Propagator prop(nx, m, 30);
  prop.set_model({Tc, radius_matrix(rng, Tc, 1e-3, 0.0), Bc, radius_matrix(rng, Bc, 1e-3, 0.0)});
  const VectorXd c = normal_matrix(rng, nx, 1, 1.0), r = VectorXd::Constant(nx, 0.01);
  const VectorXd em = VectorXd::Zero(m), er = VectorXd::Constant(m, 0.01);
  std::vector<int> seen;
  const int done = prop.project(
      K, em, er, c, r, 30,
      [&](int j, const Eigen::Ref<const VectorXd>& mid, const Eigen::Ref<const VectorXd>& rad) {
        seen.push_back(j);
        CHECK(mid.size() == nx);
        CHECK((rad.array() > 0.0).all());
        return j < 7;
      });
  CHECK(done == 7);
  CHECK(seen == std::vector<int>{1, 2, 3, 4, 5, 6, 7});
  CHECK(prop.mid(0) == c);
  CHECK(prop.rad(0) == r);
  CHECK(prop.last_rebuilds() == 1);  // unsaturated: L = all rows throughout
  CHECK(prop.project(K, em, er, c, r, 30, [](int, const auto&, const auto&) {}) ==
        30);                         // void visit
  CHECK(prop.last_rebuilds() == 0);  // same K and model: cached
  CHECK(prop.project(K, em, er, c, r, 0, [](int, const auto&, const auto&) { return true; }) == 0);
  const MatrixXd K2 = 1.01 * K;
  prop.project(K2, em, er, c, r, 5, [](int, const auto&, const auto&) { return true; });
  CHECK(prop.last_rebuilds() == 1);
  prop.set_model(prop.model());
  prop.project(K2, em, er, c, r, 5, [](int, const auto&, const auto&) { return true; });
  CHECK(prop.last_rebuilds() == 1);
  // All rows beyond a bound: the input is the bound itself, exactly.
  prop.set_bounds(VectorXd::Constant(m, 100.0), VectorXd::Constant(m, 200.0));
  prop.project(K, em, er, c, r, 1, [](int, const auto&, const auto&) { return true; });
  VectorXd um(m), ur(m);
  prop.policy_input(K, em, er, c, r, um, ur);
  CHECK(um == VectorXd::Constant(m, 100.0));
  CHECK(ur == VectorXd::Zero(m));
  const VectorXd expect_mid = Tc * c + Bc * um;
  CHECK((prop.mid(1) - expect_mid).cwiseAbs().maxCoeff() <
        1e-12 * (1.0 + expect_mid.cwiseAbs().maxCoeff()));
}

TEST_CASE("the closed-loop cache gives the tubes of an uncached projection, bit for bit",
          "[interval]") {
  // One Propagator sees a stream of projections that reuse gains in random order (more gains
  // than cache slots, saturation switching L, models replaced now and then); each tube must
  // equal, bit for bit, that of a fresh Propagator, whose cache is empty.
  scl::Rng rng(29);
  const auto same_bits = [](const MatrixXd& a, const MatrixXd& b) {
    const auto bytes = sizeof(double) * static_cast<std::size_t>(a.size());
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), bytes) == 0;
  };
  int compared = 0, cached_projections = 0, switching = 0;
  for (const Index nx : {Index{3}, Index{8}, Index{11}}) {
    for (const Index m : {Index{1}, Index{3}}) {
      const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5);
      std::vector<MatrixXd> gains;
      for (int g = 0; g < Propagator::kGainSlots + 4; ++g)
        gains.push_back(normal_matrix(rng, m, nx, 0.5));
      IntervalModel model;
      const auto new_model = [&] {
        const MatrixXd Tc = contraction(rng, nx, 0.9) + Bc * gains[0];
        model = {Tc, radius_matrix(rng, Tc, 1e-3, 0.2), Bc, radius_matrix(rng, Bc, 1e-3, 0.2)};
      };
      new_model();
      const VectorXd em = VectorXd::Constant(m, 0.01), er = VectorXd::Constant(m, 0.02);
      const VectorXd r = VectorXd::Constant(nx, 0.01);
      const double bound = 0.5 * (gains[0] * VectorXd::Ones(nx)).cwiseAbs().maxCoeff();
      const VectorXd lo = VectorXd::Constant(m, -bound), hi = VectorXd::Constant(m, bound);
      Propagator cached(nx, m, kHorizon);
      cached.set_model(model);
      cached.set_bounds(lo, hi);
      for (int t = 0; t < 300; ++t) {
        if (t % 50 == 49) {
          new_model();
          cached.set_model(model);
        }
        // Mostly a few hot gains (cache hits), sometimes any of them (evictions).
        const double pick = rng.uniform() < 0.7 ? 4.0 : static_cast<double>(gains.size());
        const auto g = static_cast<std::size_t>(pick * rng.uniform());
        const VectorXd c = normal_matrix(rng, nx, 1, 1.0);
        const auto all = [](int, const auto&, const auto&) { return true; };
        Propagator fresh(nx, m, kHorizon);
        fresh.set_model(model);
        fresh.set_bounds(lo, hi);
        REQUIRE(cached.project(gains[g], em, er, c, r, kHorizon, all) == kHorizon);
        REQUIRE(fresh.project(gains[g], em, er, c, r, kHorizon, all) == kHorizon);
        const Index cols = kHorizon + 1;
        MatrixXd cm(nx, cols), cr(nx, cols), fm(nx, cols), fr(nx, cols);
        for (int j = 0; j <= kHorizon; ++j) {
          cm.col(j) = cached.mid(j);
          cr.col(j) = cached.rad(j);
          fm.col(j) = fresh.mid(j);
          fr.col(j) = fresh.rad(j);
        }
        INFO("nx " << nx << ", m " << m << ", projection " << t << ", gain " << g);
        CHECK(same_bits(cm, fm));
        CHECK(same_bits(cr, fr));
        CHECK(cached.last_switches() == fresh.last_switches());
        CHECK(cached.last_rebuilds() <= fresh.last_rebuilds());
        if (cached.last_rebuilds() < fresh.last_rebuilds()) ++cached_projections;
        if (fresh.last_switches() > 1) ++switching;
        ++compared;
      }
    }
  }
  CHECK(compared == 1800);
  CHECK(cached_projections >= 900);  // the cache was used ...
  CHECK(switching >= 300);           // ... also across changes of L
}

TEST_CASE("the compile-time-size projection agrees with the run-time-size loop", "[interval]") {
  // nx = 2..8 take compile-time-size code (enclose, and rebuild for nx = 4, 6, 8); larger nx
  // and the padded nx = 17 the run-time-size loops. The same system padded with 17 − nx
  // decoupled zero states (zero dynamics, input, gain and box) has the same enclosure on its
  // first nx states up to the
  // rounding inflation, whose constants grow with nx (γ_k, k = 2nx + 3m + 8; a relative ~1e-14
  // per step, compounded where saturated tubes grow): a relative 1e-10 separates that from any
  // indexing error.
  scl::Rng rng(7);
  constexpr Index kPadded = 17;
  int compared = 0, saturating = 0;
  for (Index nx = 2; nx <= 16; ++nx) {
    for (int rep = 0; rep < 3; ++rep) {
      const Index m = 1 + rep;
      const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.4);
      const MatrixXd Tc = contraction(rng, nx, 0.9) + Bc * K;
      const IntervalModel model{Tc, radius_matrix(rng, Tc, 1e-2, 0.2), Bc, radius_matrix(rng, Bc, 1e-2, 0.2)};
      const VectorXd c = VectorXd(normal_matrix(rng, nx, 1, 1.0)), r = VectorXd::Constant(nx, 0.02);
      const VectorXd em = VectorXd::Constant(m, 0.01), er = VectorXd::Constant(m, 0.02);
      const double bound = rep == 0 ? kInf : 0.4 * (K * c).cwiseAbs().maxCoeff();
      const VectorXd lo = VectorXd::Constant(m, -bound), hi = VectorXd::Constant(m, bound);

      Propagator small(nx, m, kHorizon);
      small.set_model(model);
      small.set_bounds(lo, hi);
      IntervalModel padded{MatrixXd::Zero(kPadded, kPadded), MatrixXd::Zero(kPadded, kPadded),
                           MatrixXd::Zero(kPadded, m), MatrixXd::Zero(kPadded, m)};
      padded.Tc.topLeftCorner(nx, nx) = model.Tc;
      padded.Tr.topLeftCorner(nx, nx) = model.Tr;
      padded.Bc.topRows(nx) = model.Bc;
      padded.Br.topRows(nx) = model.Br;
      MatrixXd Kp = MatrixXd::Zero(m, kPadded);
      Kp.leftCols(nx) = K;
      VectorXd cp = VectorXd::Zero(kPadded), rp = VectorXd::Zero(kPadded);
      cp.head(nx) = c;
      rp.head(nx) = r;
      Propagator large(kPadded, m, kHorizon);
      large.set_model(padded);
      large.set_bounds(lo, hi);

      const auto all = [](int, const auto&, const auto&) { return true; };
      REQUIRE(small.project(K, em, er, c, r, kHorizon, all) == kHorizon);
      const int small_rebuilds = small.last_rebuilds(), small_switches = small.last_switches();
      REQUIRE(large.project(Kp, em, er, cp, rp, kHorizon, all) == kHorizon);
      if (small_switches > 1) ++saturating;
      CHECK(large.last_rebuilds() == small_rebuilds);
      CHECK(large.last_switches() == small_switches);
      for (int j = 1; j <= kHorizon; ++j) {
        const VectorXd dm = small.mid(j) - large.mid(j).head(nx);
        const VectorXd dr = small.rad(j) - large.rad(j).head(nx);
        const double scale = 1.0 + small.mid(j).cwiseAbs().maxCoeff() + small.rad(j).maxCoeff();
        INFO("nx " << nx << ", m " << m << ", step " << j);
        CHECK(dm.cwiseAbs().maxCoeff() <= 1e-10 * scale);
        CHECK(dr.cwiseAbs().maxCoeff() <= 1e-10 * scale);
        CHECK(small.rad(j).minCoeff() > 0.0);
      }
      ++compared;
    }
  }
  CHECK(compared == 45);
  CHECK(saturating >= 5);  // the saturated branches and rebuilds are compared too
}

TEST_CASE("bad input is rejected", "[interval]") {
  CHECK_THROWS_AS(Propagator(0, 1, 5), std::invalid_argument);
  CHECK_THROWS_AS(Propagator(2, -1, 5), std::invalid_argument);
  CHECK_THROWS_AS(Propagator(2, 1, -1), std::invalid_argument);
  Propagator prop(2, 1, 5);
  const VectorXd x = VectorXd::Zero(2), e = VectorXd::Zero(1);
  MatrixXd K = MatrixXd::Zero(1, 2);
  VectorXd mid(2), rad(2);
  CHECK_THROWS_AS(prop.step(x, x, e, e, mid, rad), std::logic_error);  // no model yet
  IntervalModel good{MatrixXd::Identity(2, 2), MatrixXd::Zero(2, 2), MatrixXd::Ones(2, 1),
                     MatrixXd::Zero(2, 1)};
  IntervalModel bad = good;
  bad.Tr(0, 1) = -1e-3;
  CHECK_THROWS_AS(prop.set_model(bad), std::invalid_argument);
  bad = good;
  bad.Bc(1, 0) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(prop.set_model(bad), std::invalid_argument);
  bad = good;
  bad.Br = MatrixXd::Zero(2, 2);
  CHECK_THROWS_AS(prop.set_model(bad), std::invalid_argument);
  prop.set_model(good);
  CHECK_THROWS_AS(prop.set_bounds(VectorXd::Constant(1, 1.0), VectorXd::Constant(1, 0.0)),
                  std::invalid_argument);
  CHECK_THROWS_AS(prop.set_bounds(VectorXd::Zero(2), VectorXd::Zero(2)), std::invalid_argument);
  CHECK_THROWS_AS(prop.set_bounds(VectorXd::Constant(1, std::numeric_limits<double>::quiet_NaN()),
                                  VectorXd::Zero(1)),
                  std::invalid_argument);
  auto visit = [](int, const auto&, const auto&) { return true; };
  CHECK_THROWS_AS(prop.project(K, e, e, x, x, 6, visit),
                  std::invalid_argument);  // beyond max_horizon
  CHECK_THROWS_AS(prop.project(K, e, e, x, x, -1, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project(MatrixXd::Zero(2, 2), e, e, x, x, 3, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project(K, e, -VectorXd::Ones(1), x, x, 3, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.project(K, e, e, x, -VectorXd::Ones(2), 3, visit), std::invalid_argument);
  CHECK_THROWS_AS(prop.step(x, x, e, e, mid, mid), std::invalid_argument);  // outputs overlap
  VectorXd xm = x;
  CHECK_THROWS_AS(prop.step(xm, x, e, e, xm, rad), std::invalid_argument);  // output overlaps input
  CHECK_THROWS_AS(prop.step(x, x, e, -VectorXd::Ones(1), mid, rad), std::invalid_argument);
  REQUIRE(std::fesetround(FE_UPWARD) == 0);
  bool threw = false;
  try {
    prop.step(x, x, e, e, mid, rad);
  } catch (const std::logic_error&) {
    threw = true;
  }
  std::fesetround(FE_TONEAREST);
  CHECK(threw);
}

TEST_CASE("the allocation guards of this test are live", "[interval]") {
  bool caught = false;
  long news = 0;
  static const void* volatile sink = nullptr;
  {
    NoAllocation guard;
    try {
      VectorXd v(1000);
      sink = v.data();
    } catch (const scl_test::EigenAssertion&) {
      caught = true;
    }
    auto p = std::make_unique<std::vector<int>>(1000);
    sink = p->data();
    news = guard.news();
  }
  CHECK(caught);
  CHECK(news >= 1);
  CHECK(sink != nullptr);
}

TEST_CASE("step, policy_input, project and project_zonotope do not allocate", "[interval]") {
  scl::Rng rng(17);
  constexpr Index nx = 8, m = 3;
  const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
  const MatrixXd Tc = contraction(rng, nx, 0.9) + Bc * K;
  Propagator prop(nx, m, kHorizon, 2);
  prop.set_model({Tc, radius_matrix(rng, Tc, 1e-2, 0.2), Bc, radius_matrix(rng, Bc, 1e-2, 0.2)});
  const VectorXd c = 3.0 * VectorXd(normal_matrix(rng, nx, 1, 1.0)),
                 r = VectorXd::Constant(nx, 0.05);
  const double typical = (K * c).cwiseAbs().maxCoeff();
  prop.set_bounds(VectorXd::Constant(m, -0.3 * typical), VectorXd::Constant(m, 0.3 * typical));
  const VectorXd em = VectorXd::Constant(m, 0.01), er = VectorXd::Constant(m, 0.02);
  const MatrixXd K2 = 0.9 * K;
  VectorXd um(m), ur(m), mid(nx), rad(nx);
  bool threw = false;
  int steps = 0, stopped = 0, rebuilds = 0, zsteps = 0, zswitches = 0, zreductions = 0;
  double total = 0.0;
  long news = 0;
  {
    NoAllocation guard;
    try {
      prop.policy_input(K, em, er, c, r, um, ur);
      prop.step(c, r, um, ur, mid, rad);
      steps = prop.project(
          K, em, er, c, r, kHorizon,
          [&](int, const Eigen::Ref<const VectorXd>& cj, const Eigen::Ref<const VectorXd>& rj) {
            total += cj.sum() + rj.sum();
            return true;
          });
      rebuilds = prop.last_switches();
      stopped = prop.project(K2, em, er, c, r, kHorizon,
                             [](int j, const auto&, const auto&) { return j < 4; });
      prop.project(K2, em, er, c, r, kHorizon, [](int, const auto&, const auto&) {});
      zsteps = prop.project_zonotope(
          K, em, er, c, r, kHorizon,
          [&](int, const Eigen::Ref<const VectorXd>& cj, const Eigen::Ref<const VectorXd>& rj) {
            total += cj.sum() + rj.sum();
            return true;
          });
      zswitches = prop.last_switches();
      zreductions = prop.last_reductions();
    } catch (const std::exception&) {
      threw = true;
    }
    news = guard.news();
  }
  CHECK_FALSE(threw);
  CHECK(news == 0);
  CHECK(steps == kHorizon);
  CHECK(stopped == 4);
  CHECK(rebuilds >= 2);  // saturation changed the set L during the projection: switches covered
  CHECK(zsteps == kHorizon);
  CHECK(zswitches >= 2);
  CHECK(zreductions > 0);
  CHECK(std::isfinite(total));
}

TEST_CASE("the AVX2 builds (enclosure loop, presaturation rows) give the SSE2 enclosures bit for bit",
          "[interval]") {
  // nx > 8 runs enclose_loop (the quadrotor's safe stages: 14); with wide_vectors() its AVX2
  // build (enclose_registers up to nx = 16, the AVX2 loop beyond), and with three or four inputs
  // the presaturation rows run in one AVX2 register at every nx. Same operations per entry in the same order, so the tubes must be equal bit for bit,
  // saturated or not, with model uncertainty and excitation.
  if (!Propagator::avx2_available()) {
    WARN("no AVX2 on this CPU: nothing to compare");
    return;
  }
  scl::Rng rng(26);
  for (int trial = 0; trial < 68; ++trial) {
    // nx 9..16 in registers, 17, 18 not; every nx with three and four inputs (their presaturation
    // rows share one AVX2 register).
    const Index nx = 2 + trial % 17, m = 1 + trial % 4;
    const MatrixXd Bc = normal_matrix(rng, nx, m, 0.5), K = normal_matrix(rng, m, nx, 0.5);
    const MatrixXd Tc = contraction(rng, nx, 0.95) + Bc * K;
    const MatrixXd Tr = 1e-3 * normal_matrix(rng, nx, nx, 1.0).cwiseAbs();
    const MatrixXd Br = 1e-3 * normal_matrix(rng, nx, m, 1.0).cwiseAbs();
    const VectorXd x0 = normal_matrix(rng, nx, 1, 1.0);
    const VectorXd r0 = 0.01 * normal_matrix(rng, nx, 1, 1.0).cwiseAbs();
    const VectorXd em = normal_matrix(rng, m, 1, 0.05);
    const VectorXd er = 0.1 * normal_matrix(rng, m, 1, 1.0).cwiseAbs();
    const double bound = trial % 2 == 1 ? 0.5 * (K * x0).cwiseAbs().maxCoeff() + 1e-3 : kInf;
    Propagator wide(nx, m, kHorizon), narrow(nx, m, kHorizon);
    narrow.set_wide_vectors(false);
    REQUIRE(wide.wide_vectors());
    REQUIRE(!narrow.wide_vectors());
    for (Propagator* p : {&wide, &narrow}) {
      p->set_model({Tc, Tr, Bc, Br});
      p->set_bounds(VectorXd::Constant(m, -bound), VectorXd::Constant(m, bound));
    }
    const auto all = [](int, const auto&, const auto&) { return true; };
    REQUIRE(wide.project(K, em, er, x0, r0, kHorizon, all) == kHorizon);
    REQUIRE(narrow.project(K, em, er, x0, r0, kHorizon, all) == kHorizon);
    for (int j = 0; j <= kHorizon; ++j) {
      CHECK(std::memcmp(wide.mid(j).data(), narrow.mid(j).data(), sizeof(double) * nx) == 0);
      CHECK(std::memcmp(wide.rad(j).data(), narrow.rad(j).data(), sizeof(double) * nx) == 0);
    }
    VectorXd mw(nx), rw(nx), mn(nx), rn(nx);
    const VectorXd u = normal_matrix(rng, m, 1, 1.0), ur = 0.1 * u.cwiseAbs();
    wide.step(x0, r0, u, ur, mw, rw);
    narrow.step(x0, r0, u, ur, mn, rn);
    CHECK(std::memcmp(mw.data(), mn.data(), sizeof(double) * nx) == 0);
    CHECK(std::memcmp(rw.data(), rn.data(), sizeof(double) * nx) == 0);
  }
}
