// Plant models (SPEC §2): cascaded mass-spring-damper eigenvalues and names, the linearised
// quadrotor's structure and rotor mapping, generic LTI construction, discretisation and stepping.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <stdexcept>
#include <string>
#include <vector>

#include "linalg/eig.hpp"
#include "linalg/zoh.hpp"
#include "plant/lti.hpp"
#include "plant/mass_spring_damper.hpp"
#include "plant/quadrotor.hpp"

using scl::plant::LtiModel;
using scl::plant::Mass;
using scl::plant::MsdParams;
using scl::plant::QuadrotorParams;

namespace {

// SPEC §2 prints the open-loop eigenvalues with 3 decimals: half a unit of the last digit.
constexpr double kPrintedHalfUnit = 0.5e-3;
// Structural entries (1, 1/m, ±g) are computed with one division: exact to rounding.
constexpr double kExact = 1e-15;

// Thesis Table 1, masses named from the wall outwards.
const Mass kM1{"m1", 0.3, -1.0, 6.0};
const Mass kM2{"m2", 0.8, 3.0, -1.0};
const Mass kM3{"m3", 0.4, 4.0, 3.0};

// Every expected eigenvalue is matched to a distinct computed one within `tol`.
void check_eigenvalues(const Eigen::MatrixXd& A, const std::vector<std::complex<double>>& expected,
                       double tol) {
  const Eigen::VectorXcd ev = scl::linalg::eigenvalues(A);
  REQUIRE(static_cast<std::size_t>(ev.size()) == expected.size());
  std::vector<bool> used(expected.size(), false);
  for (Eigen::Index i = 0; i < ev.size(); ++i) {
    std::size_t best = expected.size();
    double best_d = 1e300;
    for (std::size_t j = 0; j < expected.size(); ++j) {
      const double d = std::abs(ev(i) - expected[j]);
      if (!used[j] && d < best_d) {
        best = j;
        best_d = d;
      }
    }
    INFO("computed eigenvalue " << ev(i) << ", nearest expected distance " << best_d);
    REQUIRE(best < expected.size());
    CHECK(std::abs(ev(i).real() - expected[best].real()) <= tol);
    CHECK(std::abs(ev(i).imag() - expected[best].imag()) <= tol);
    used[best] = true;
  }
}

std::vector<std::string> names(std::initializer_list<const char*> l) {
  return std::vector<std::string>(l.begin(), l.end());
}

}  // namespace

TEST_CASE("MSD open-loop eigenvalues match SPEC §2", "[plant][msd]") {
  using C = std::complex<double>;
  SECTION("1-MSD: mass m3 alone") {
    const LtiModel m = scl::plant::mass_spring_damper(MsdParams{{kM3}});
    check_eigenvalues(m.A, {C(-1.734, 0), C(-5.766, 0)}, kPrintedHalfUnit);
    CHECK(m.state_names == names({"m3.x", "m3.v"}));
    CHECK(m.input_names == names({"m3.f"}));
  }
  SECTION("2-MSD: masses m2, m3") {
    const LtiModel m = scl::plant::mass_spring_damper(MsdParams{{kM2, kM3}});
    // SPEC §2 prints −1.645 for the second real eigenvalue, but the characteristic polynomial
    // (checked below) has its root at −1.644467, which rounds to −1.644: a rounding slip in the
    // SPEC, the other printed values round correctly.
    check_eigenvalues(m.A, {C(-9.110, 0), C(-1.644, 0), C(0.377, 1.537), C(0.377, -1.537)},
                      kPrintedHalfUnit);
    // Independent of the matrix assembly: det(M s² + C s + K) with M = diag(0.8, 0.4),
    // C = [[c2 + c3, −c3], [−c3, c3]], K = [[k2 + k3, −k3], [−k3, k3]] expands to
    // 0.32 s⁴ + 3.2 s³ + 3 s² + 5 s + 12.
    const Eigen::VectorXcd ev = scl::linalg::eigenvalues(m.A);
    for (Eigen::Index i = 0; i < ev.size(); ++i) {
      const std::complex<double> s = ev(i);
      const std::complex<double> p = (((0.32 * s + 3.2) * s + 3.0) * s + 5.0) * s + 12.0;
      CHECK(std::abs(p) <= 1e-10);
    }
    const auto near = [&](double x) {
      for (Eigen::Index i = 0; i < ev.size(); ++i)
        if (std::abs(ev(i) - x) < 1e-5) return true;
      return false;
    };
    CHECK(near(-1.644467));
    CHECK(m.state_names == names({"m2.x", "m3.x", "m2.v", "m3.v"}));
    CHECK(m.input_names == names({"m2.f", "m3.f"}));
  }
  SECTION("3-MSD: thesis Table 1") {
    const LtiModel m = scl::plant::mass_spring_damper(MsdParams{{kM1, kM2, kM3}});
    check_eigenvalues(m.A,
                      {C(-16.738, 0), C(-8.790, 0), C(0.186, 1.771), C(0.186, -1.771),
                       C(0.160, 0), C(-1.671, 0)},
                      kPrintedHalfUnit);
    CHECK(m.state_names == names({"m1.x", "m2.x", "m3.x", "m1.v", "m2.v", "m3.v"}));
    CHECK(m.input_names == names({"m1.f", "m2.f", "m3.f"}));
    CHECK_FALSE(m.discrete);
  }
}

TEST_CASE("MSD matrices have the cascade structure", "[plant][msd]") {
  const LtiModel m = scl::plant::mass_spring_damper(MsdParams{{kM1, kM2, kM3}});
  const Eigen::Index N = 3;
  REQUIRE(m.n() == 2 * N);
  REQUIRE(m.m() == N);
  // x_i' = v_i
  CHECK(m.A.topLeftCorner(N, N).isZero(0.0));
  CHECK((m.A.topRightCorner(N, N) - Eigen::MatrixXd::Identity(N, N)).norm() == 0.0);
  // One force per mass: B = [0; diag(1/m_i)].
  CHECK(m.B.topRows(N).isZero(0.0));
  const double mass[3] = {kM1.m, kM2.m, kM3.m};
  for (Eigen::Index i = 0; i < N; ++i)
    for (Eigen::Index j = 0; j < N; ++j)
      CHECK(m.B(N + i, j) == Approx(i == j ? 1.0 / mass[i] : 0.0).margin(kExact));
  // Mass 2 row: −(k2 + k3)/m2 on x2, k2/m2 on x1, k3/m2 on x3 (springs to both neighbours).
  CHECK(m.A(N + 1, 1) == Approx(-(kM2.k + kM3.k) / kM2.m).epsilon(kExact));
  CHECK(m.A(N + 1, 0) == Approx(kM2.k / kM2.m).epsilon(kExact));
  CHECK(m.A(N + 1, 2) == Approx(kM3.k / kM2.m).epsilon(kExact));
  CHECK(m.A(N + 1, N + 1) == Approx(-(kM2.c + kM3.c) / kM2.m).epsilon(kExact));
  // The last mass sees only its own link; the first is tied to the wall.
  CHECK(m.A(N + 2, 0) == 0.0);
  CHECK(m.A(N + 2, 2) == Approx(-kM3.k / kM3.m).epsilon(kExact));
  CHECK(m.A(N + 0, 0) == Approx(-(kM1.k + kM2.k) / kM1.m).epsilon(kExact));
  // Momentum balance: with no wall link the columns of the force rows weighted by mass cancel.
  MsdParams free_chain{{{"a", 1.0, 0.0, 0.0}, {"b", 2.0, 5.0, 0.7}}};
  const LtiModel f = scl::plant::mass_spring_damper(free_chain);
  const Eigen::RowVector2d masses(1.0, 2.0);
  CHECK((masses * f.A.bottomRows(2)).norm() <= kExact * 10);
}

TEST_CASE("MSD rejects invalid parameters", "[plant][msd]") {
  CHECK_THROWS_AS(scl::plant::mass_spring_damper(MsdParams{}), std::invalid_argument);
  CHECK_THROWS_AS(scl::plant::mass_spring_damper(MsdParams{{{"a", 0.0, 1.0, 1.0}}}),
                  std::invalid_argument);
  CHECK_THROWS_AS(scl::plant::mass_spring_damper(MsdParams{{{"a", -1.0, 1.0, 1.0}}}),
                  std::invalid_argument);
  CHECK_THROWS_AS(scl::plant::mass_spring_damper(MsdParams{{kM3, kM3}}), std::invalid_argument);
}

TEST_CASE("quadrotor 8-state model structure", "[plant][quadrotor]") {
  const QuadrotorParams p;  // thesis Table 4
  const LtiModel m = scl::plant::quadrotor(p);
  CHECK(m.state_names == names({"phi", "theta", "psi", "p", "q", "r", "w", "z"}));
  CHECK(m.input_names == names({"f_t", "tau_x", "tau_y", "tau_z"}));
  REQUIRE(m.n() == 8);
  REQUIRE(m.m() == 4);
  auto s = [&](const char* n) { return scl::plant::index_of(m.state_names, n); };
  auto u = [&](const char* n) { return scl::plant::index_of(m.input_names, n); };
  // Kinematics: φ̇ = p, θ̇ = q, ψ̇ = r, ż = w; nothing else in A.
  CHECK(m.A(s("phi"), s("p")) == 1.0);
  CHECK(m.A(s("theta"), s("q")) == 1.0);
  CHECK(m.A(s("psi"), s("r")) == 1.0);
  CHECK(m.A(s("z"), s("w")) == 1.0);
  CHECK(m.A.cwiseAbs().sum() == 4.0);
  // Dynamics: ṗ = τx/Ixx, q̇ = τy/Iyy, ṙ = τz/Izz, ẇ = −f_t/m; nothing else in B.
  CHECK(m.B(s("p"), u("tau_x")) == Approx(1.0 / 0.045667).epsilon(kExact));
  CHECK(m.B(s("q"), u("tau_y")) == Approx(1.0 / 0.045667).epsilon(kExact));
  CHECK(m.B(s("r"), u("tau_z")) == Approx(1.0 / 0.090667).epsilon(kExact));
  CHECK(m.B(s("w"), u("f_t")) == Approx(-1.0 / 1.60).epsilon(kExact));
  CHECK((m.B.array() != 0.0).count() == 4);
}

TEST_CASE("quadrotor 12-state model structure", "[plant][quadrotor]") {
  QuadrotorParams p;
  p.reduced = false;
  const LtiModel m = scl::plant::quadrotor(p);
  CHECK(m.state_names ==
        names({"phi", "theta", "psi", "p", "q", "r", "u", "v", "w", "x", "y", "z"}));
  REQUIRE(m.n() == 12);
  auto s = [&](const char* n) { return scl::plant::index_of(m.state_names, n); };
  auto u = [&](const char* n) { return scl::plant::index_of(m.input_names, n); };
  CHECK(m.A(s("phi"), s("p")) == 1.0);
  CHECK(m.A(s("theta"), s("q")) == 1.0);
  CHECK(m.A(s("psi"), s("r")) == 1.0);
  CHECK(m.A(s("z"), s("w")) == 1.0);
  CHECK(m.A(s("x"), s("u")) == 1.0);
  CHECK(m.A(s("y"), s("v")) == 1.0);
  // Gravity couplings at hover: u̇ = −g θ, v̇ = g φ.
  CHECK(m.A(s("u"), s("theta")) == -p.g);
  CHECK(m.A(s("v"), s("phi")) == p.g);
  CHECK((m.A.array() != 0.0).count() == 8);
  CHECK(m.B(s("p"), u("tau_x")) == Approx(1.0 / p.Ixx).epsilon(kExact));
  CHECK(m.B(s("w"), u("f_t")) == Approx(-1.0 / p.mass).epsilon(kExact));
  CHECK((m.B.array() != 0.0).count() == 4);
  // The 8-state model is the restriction to [φ θ ψ p q r w z].
  const LtiModel r = scl::plant::quadrotor(QuadrotorParams{});
  for (Eigen::Index i = 0; i < r.n(); ++i) {
    const int fi = s(r.state_names[i].c_str());
    REQUIRE(fi >= 0);
    CHECK(r.B.row(i) == m.B.row(fi));
    for (Eigen::Index j = 0; j < r.n(); ++j)
      CHECK(r.A(i, j) == m.A(fi, s(r.state_names[j].c_str())));
  }
}

TEST_CASE("quadrotor rotor mapping xi (Eq. 15) is invertible and B_Omega = B xi",
          "[plant][quadrotor]") {
  const QuadrotorParams p;
  const Eigen::Matrix4d xi = scl::plant::rotor_mapping(p);
  const double b = p.b, d = p.d;
  const double l = p.arm_length * std::sin(M_PI / 4);  // |l_ix| = |l_iy| at ±45°, ±135°
  Eigen::Matrix4d expected;
  expected << b, b, b, b,             //
      -b * l, -b * l, b * l, b * l,   //
      b * l, -b * l, -b * l, b * l,   //
      d, -d, d, -d;
  CHECK((xi - expected).norm() <= kExact * expected.norm());
  // Equal rotor speeds give pure thrust, no torque.
  const Eigen::Vector4d hover = xi * Eigen::Vector4d::Constant(1000.0);
  CHECK(hover(0) == Approx(4000.0 * b));
  CHECK(hover.tail<3>().norm() <= 1e-12 * hover(0));

  const Eigen::FullPivLU<Eigen::Matrix4d> lu(xi);
  CHECK(lu.isInvertible());
  const Eigen::Matrix4d inv = xi.inverse();
  CHECK((inv * xi - Eigen::Matrix4d::Identity()).norm() <= 1e-12);
  CHECK((xi * inv - Eigen::Matrix4d::Identity()).norm() <= 1e-12);

  for (bool reduced : {true, false}) {
    QuadrotorParams q = p;
    q.reduced = reduced;
    const LtiModel base = scl::plant::quadrotor(q);
    const LtiModel rotor = scl::plant::quadrotor_rotor_input(q);
    CHECK(rotor.A == base.A);
    CHECK((rotor.B - base.B * xi).norm() <= kExact * rotor.B.norm());
    CHECK(rotor.input_names == names({"Omega1", "Omega2", "Omega3", "Omega4"}));
    CHECK(rotor.state_names == base.state_names);
    // The exact policy mapping of SPEC §7 stage 5: K_Omega = xi⁻¹ K gives the same closed loop.
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(4, base.n());
    for (Eigen::Index i = 0; i < K.rows(); ++i)
      for (Eigen::Index j = 0; j < K.cols(); ++j) K(i, j) = 0.1 * (i + 1) - 0.05 * j;
    const Eigen::MatrixXd K_omega = inv * K;
    CHECK((rotor.B * K_omega - base.B * K).norm() <= 1e-12 * (base.B * K).norm());
  }
}

TEST_CASE("quadrotor rejects non-positive inertia or mass", "[plant][quadrotor]") {
  QuadrotorParams p;
  p.Ixx = 0.0;
  CHECK_THROWS_AS(scl::plant::quadrotor(p), std::invalid_argument);
  p = QuadrotorParams{};
  p.mass = -1.0;
  CHECK_THROWS_AS(scl::plant::quadrotor(p), std::invalid_argument);
}

TEST_CASE("generic LTI construction and names", "[plant][lti]") {
  scl::plant::LtiParams lp;
  lp.A = Eigen::MatrixXd::Identity(3, 3);
  lp.B = Eigen::MatrixXd::Ones(3, 2);
  SECTION("default names") {
    const LtiModel m = scl::plant::make_lti(lp);
    CHECK(m.state_names == names({"x0", "x1", "x2"}));
    CHECK(m.input_names == names({"u0", "u1"}));
    CHECK(scl::plant::index_of(m.state_names, "x2") == 2);
    CHECK(scl::plant::index_of(m.state_names, "nope") == -1);
  }
  SECTION("given names are kept") {
    lp.state_names = names({"a", "b", "c"});
    lp.input_names = names({"f", "g"});
    const LtiModel m = scl::plant::make_lti(lp);
    CHECK(m.state_names == lp.state_names);
    CHECK(m.input_names == lp.input_names);
  }
  SECTION("invalid shapes and names throw") {
    auto bad = lp;
    bad.A = Eigen::MatrixXd::Identity(3, 2);
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.A = Eigen::MatrixXd();
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.B = Eigen::MatrixXd::Ones(2, 2);
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.B = Eigen::MatrixXd::Ones(3, 0);
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.state_names = names({"a", "b"});
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.state_names = names({"a", "b", "a"});
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
    bad = lp;
    bad.input_names = names({"f"});
    CHECK_THROWS_AS(scl::plant::make_lti(bad), std::invalid_argument);
  }
}

TEST_CASE("discretise: ZOH of continuous models, pass-through of discrete ones", "[plant][lti]") {
  const LtiModel c = scl::plant::mass_spring_damper(MsdParams{{kM2, kM3}});
  const double dt = 0.01;
  const LtiModel d = scl::plant::discretise(c, dt);
  CHECK(d.discrete);
  CHECK(d.dt == dt);
  CHECK(d.state_names == c.state_names);
  CHECK(d.input_names == c.input_names);
  const auto z = scl::linalg::zoh(c.A, c.B, dt);
  CHECK(d.A == z.A);
  CHECK(d.B == z.B);
  // Discrete eigenvalues are e^{λ dt} of the continuous ones: moduli e^{Re λ dt}.
  const Eigen::VectorXcd lc = scl::linalg::eigenvalues(c.A);
  const Eigen::VectorXcd ld = scl::linalg::eigenvalues(d.A);
  double max_c = -1e300;
  for (Eigen::Index i = 0; i < lc.size(); ++i) max_c = std::max(max_c, lc(i).real());
  CHECK(scl::linalg::spectral_radius(d.A) == Approx(std::exp(max_c * dt)).epsilon(1e-12));
  CHECK(ld.size() == lc.size());

  // A discrete model passes through with the same dt and is rejected with another.
  CHECK(scl::plant::discretise(d, dt).A == d.A);
  CHECK_THROWS_AS(scl::plant::discretise(d, 0.02), std::invalid_argument);
  // A model given as discrete in the config (dt not yet known) takes the stage's dt.
  scl::plant::LtiParams lp;
  lp.A = d.A;
  lp.B = d.B;
  lp.discrete = true;
  const LtiModel given = scl::plant::discretise(scl::plant::make_lti(lp), 0.05);
  CHECK(given.dt == 0.05);
  CHECK(given.A == d.A);
}

TEST_CASE("Plant::step computes A x + B u", "[plant][lti]") {
  const LtiModel d =
      scl::plant::discretise(scl::plant::mass_spring_damper(MsdParams{{kM1, kM2, kM3}}), 0.01);
  scl::plant::Plant plant(d);
  CHECK(plant.state().size() == 6);
  CHECK(plant.state().isZero(0.0));
  Eigen::VectorXd x(6);
  x << 0.1, -0.2, 0.15, 0.05, 0.0, -0.25;
  plant.reset(x);
  CHECK(plant.state() == x);
  Eigen::VectorXd manual = x;
  for (int k = 0; k < 100; ++k) {
    Eigen::VectorXd u(3);
    u << std::sin(0.1 * k), 0.5, -std::cos(0.05 * k);
    plant.step(u);
    manual = d.A * manual + d.B * u;
  }
  CHECK((plant.state() - manual).norm() <= 1e-14 * manual.norm());
  CHECK(plant.model().A == d.A);

  // Plant simulates the true discrete model only.
  const LtiModel c = scl::plant::mass_spring_damper(MsdParams{{kM3}});
  CHECK_THROWS_AS(scl::plant::Plant(c), std::invalid_argument);
}

TEST_CASE("ZOH plant agrees with a fine integration of the continuous MSD", "[plant][lti]") {
  // Exact ZOH: one step of dt with constant u equals many RK4 sub-steps of the ODE.
  const LtiModel c = scl::plant::mass_spring_damper(MsdParams{{kM2, kM3}});
  const double dt = 0.01;
  const LtiModel d = scl::plant::discretise(c, dt);
  Eigen::VectorXd x(4), u(2);
  x << 0.1, -0.1, 0.2, 0.0;
  u << 1.5, -0.5;
  Eigen::VectorXd y = x;
  const int sub = 100;
  const double h = dt / sub;
  auto f = [&](const Eigen::VectorXd& s) -> Eigen::VectorXd { return c.A * s + c.B * u; };
  for (int i = 0; i < sub; ++i) {
    const Eigen::VectorXd k1 = f(y), k2 = f(y + 0.5 * h * k1), k3 = f(y + 0.5 * h * k2),
                          k4 = f(y + h * k3);
    y += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  // RK4 with h = 1e-4 and ‖A‖ ~ 10: local error ~ (h‖A‖)^5 per step, far below 1e-12.
  CHECK((d.A * x + d.B * u - y).norm() <= 1e-12);
}
