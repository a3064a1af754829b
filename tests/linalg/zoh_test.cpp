// Zero-order hold by the block matrix exponential (SPEC §2) against closed forms.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "linalg/eig.hpp"
#include "linalg/zoh.hpp"

using scl::linalg::expm;
using scl::linalg::zoh;

namespace {
// Padé scaling-and-squaring is accurate to a few ulps times ‖M‖ on these small, well-scaled
// matrices; 1e-13 relative leaves room for the squarings.
constexpr double kExpmTol = 1e-13;
}  // namespace

TEST_CASE("ZOH of a scalar system matches e^{a dt} and (e^{a dt} - 1)/a b", "[zoh]") {
  const double b = 2.5;
  for (double a : {-0.7, -20.0, 0.3, 3.0}) {
    for (double dt : {0.001, 0.01, 0.1, 1.0}) {
      INFO("a = " << a << ", dt = " << dt);
      const auto d = zoh(Eigen::MatrixXd::Constant(1, 1, a), Eigen::MatrixXd::Constant(1, 1, b), dt);
      REQUIRE(d.A.rows() == 1);
      REQUIRE(d.A.cols() == 1);
      REQUIRE(d.B.rows() == 1);
      REQUIRE(d.B.cols() == 1);
      CHECK(d.A(0, 0) == Approx(std::exp(a * dt)).epsilon(kExpmTol));
      CHECK(d.B(0, 0) == Approx(std::expm1(a * dt) / a * b).epsilon(kExpmTol));
    }
  }
  SECTION("a = 0: a pure integrator, B_d = b dt") {
    const auto d = zoh(Eigen::MatrixXd::Zero(1, 1), Eigen::MatrixXd::Constant(1, 1, b), 0.05);
    CHECK(d.A(0, 0) == Approx(1.0).epsilon(kExpmTol));
    CHECK(d.B(0, 0) == Approx(b * 0.05).epsilon(kExpmTol));
  }
}

TEST_CASE("ZOH of the double integrator", "[zoh]") {
  Eigen::MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  for (double dt : {0.01, 0.1, 2.0}) {
    INFO("dt = " << dt);
    const auto d = zoh(A, B, dt);
    Eigen::MatrixXd Ad(2, 2), Bd(2, 1);
    Ad << 1, dt, 0, 1;
    Bd << 0.5 * dt * dt, dt;
    CHECK((d.A - Ad).norm() <= kExpmTol * Ad.norm());
    CHECK((d.B - Bd).norm() <= kExpmTol * Bd.norm());
  }
}

TEST_CASE("ZOH of a two-input damped oscillator: semigroup property and eigenvalue map", "[zoh]") {
  // Two steps of dt equal one step of 2 dt: A_2dt = A_dt², B_2dt = A_dt B_dt + B_dt.
  Eigen::MatrixXd A(2, 2), B(2, 2);
  A << 0, 1, -10, -7.5;
  B << 0, 0.3, 2.5, -1;
  const auto d1 = zoh(A, B, 0.01);
  const auto d2 = zoh(A, B, 0.02);
  CHECK((d2.A - d1.A * d1.A).norm() <= kExpmTol * d2.A.norm());
  CHECK((d2.B - (d1.A * d1.B + d1.B)).norm() <= kExpmTol * d2.B.norm());
  // Eigenvalues map as λ_d = e^{λ dt}; here λ = (−7.5 ± √16.25)/2, both real.
  const auto lc = scl::linalg::eigenvalues(A);
  const auto ld = scl::linalg::eigenvalues(d1.A);
  std::vector<double> expected, got;
  for (Eigen::Index i = 0; i < 2; ++i) {
    REQUIRE(std::abs(lc(i).imag()) == 0.0);
    expected.push_back(std::exp(lc(i).real() * 0.01));
    got.push_back(ld(i).real());
  }
  std::sort(expected.begin(), expected.end());
  std::sort(got.begin(), got.end());
  for (std::size_t i = 0; i < 2; ++i) CHECK(got[i] == Approx(expected[i]).epsilon(1e-12));
}

TEST_CASE("expm of rotation generators is a rotation", "[zoh]") {
  SECTION("2-D: expm(theta [0 -1; 1 0]) = [cos -sin; sin cos]") {
    for (double theta : {0.0, 0.3, M_PI / 2, 2.0, 10.0}) {
      INFO("theta = " << theta);
      Eigen::MatrixXd J(2, 2);
      J << 0, -1, 1, 0;
      Eigen::MatrixXd Rexact(2, 2);
      Rexact << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
      const Eigen::MatrixXd Rm = expm(theta * J);
      CHECK((Rm - Rexact).norm() <= kExpmTol * std::max(1.0, theta));
    }
  }
  SECTION("3-D: Rodrigues' formula for an axis-angle generator") {
    Eigen::Vector3d axis(1.0, -2.0, 0.5);
    axis.normalize();
    const double theta = 1.3;
    Eigen::Matrix3d K;
    K << 0, -axis(2), axis(1), axis(2), 0, -axis(0), -axis(1), axis(0), 0;
    const Eigen::Matrix3d Rexact =
        Eigen::Matrix3d::Identity() + std::sin(theta) * K + (1 - std::cos(theta)) * K * K;
    const Eigen::MatrixXd Rm = expm(theta * Eigen::MatrixXd(K));
    CHECK((Rm - Eigen::MatrixXd(Rexact)).norm() <= kExpmTol);
    CHECK((Rm.transpose() * Rm - Eigen::MatrixXd::Identity(3, 3)).norm() <= kExpmTol);
    CHECK(Rm.determinant() == Approx(1.0).epsilon(kExpmTol));
  }
  SECTION("harmonic oscillator: expm([0 1; -w^2 0] t)") {
    const double w = 3.0, t = 0.7;
    Eigen::MatrixXd F(2, 2);
    F << 0, 1, -w * w, 0;
    Eigen::MatrixXd E(2, 2);
    E << std::cos(w * t), std::sin(w * t) / w, -w * std::sin(w * t), std::cos(w * t);
    CHECK((expm(F * t) - E).norm() <= kExpmTol * E.norm());
  }
}

TEST_CASE("expm and zoh edge cases", "[zoh]") {
  CHECK(expm(Eigen::MatrixXd::Zero(3, 3)).isApprox(Eigen::MatrixXd::Identity(3, 3)));
  CHECK(expm(Eigen::MatrixXd()).size() == 0);
  CHECK_THROWS_AS(expm(Eigen::MatrixXd::Zero(2, 3)), std::invalid_argument);

  const Eigen::MatrixXd A = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::MatrixXd B = Eigen::MatrixXd::Ones(2, 1);
  CHECK_THROWS_AS(zoh(A, B, 0.0), std::invalid_argument);
  CHECK_THROWS_AS(zoh(A, B, -0.1), std::invalid_argument);
  CHECK_THROWS_AS(zoh(A, B, std::nan("")), std::invalid_argument);
  CHECK_THROWS_AS(zoh(Eigen::MatrixXd::Identity(2, 3), B, 0.1), std::invalid_argument);
  CHECK_THROWS_AS(zoh(A, Eigen::MatrixXd::Ones(3, 1), 0.1), std::invalid_argument);
}
