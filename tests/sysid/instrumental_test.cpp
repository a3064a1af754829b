// scl::sysid::InstrumentalIdentifier (issue 17) on seeded generated plants (tests/experiment/
// generated_plants.hpp, discretised by ZOH) under noisy state feedback u_k = −K y_k + e_k,
// y_k = x_k + v_k: exact on noise-free data; under noise least squares is biased (the truth
// outside its bounds) while the instrumental bounds cover the truth and the error falls with N.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "../experiment/generated_plants.hpp"
#include "common/rng.hpp"
#include "sysid/instrumental_identifier.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "sysid_test_util.hpp"

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using scl::Rng;
using scl::sysid::BoundType;
using scl::sysid::Estimator;
using scl::sysid::IdentifierOptions;
using scl::sysid::InstrumentalIdentifier;
using scl::sysid::LeastSquaresIdentifier;
using scl::sysid::UncertainModel;
namespace t = scl::sysid::test;

namespace {

// Noise-free data: the estimate is the truth up to the rounding of the solve (κ of the
// equilibrated M times ε; measured ~1e-12 here).
constexpr double kExactTol = 1e-9;
constexpr double kDt = 0.05;

struct Plant {
  MatrixXd A, B, K, F;
};

// ZOH of a generated plant and the discrete LQR gain (Q = I, R = I) by Riccati iteration.
Plant generated_plant(Rng& rng) {
  const scl_test::Generated g = scl_test::generate(rng);
  const Index n = g.A.rows(), m = g.B.cols();
  MatrixXd Z = MatrixXd::Zero(n + m, n + m);
  Z.topLeftCorner(n, n) = g.A * kDt;
  Z.topRightCorner(n, m) = g.B * kDt;
  const MatrixXd E = t::expm(Z);
  Plant p{E.topLeftCorner(n, n), E.topRightCorner(n, m), MatrixXd(), t::oscillator(0.3)};
  MatrixXd P = MatrixXd::Identity(n, n);
  for (int it = 0; it < 5000; ++it) {
    p.K = (MatrixXd::Identity(m, m) + p.B.transpose() * P * p.B)
              .ldlt()
              .solve(p.B.transpose() * P * p.A);
    P = MatrixXd::Identity(n, n) + p.A.transpose() * P * (p.A - p.B * p.K);
  }
  return p;
}

struct Noisy {
  double noise_std{0.0};       ///< σ of the white measurement noise on every state
  double excitation_std{1.0};  ///< σ of the white excitation e_k
};

// Closed loop u_k = −K y_k + e_k; feeds (y_k, u_k, y_{k+1}, r_k, r_{k+1}, e_k) to `id`.
template <class Id>
void run_closed_loop(const Plant& p, Index N, Rng& rng, const Noisy& o, Id& id) {
  const Index n = p.A.rows(), m = p.B.cols();
  VectorXd x = 0.2 * t::normal_matrix(rng, n, 1);
  VectorXd y = x + o.noise_std * t::normal_matrix(rng, n, 1);
  VectorXd r(2), r_next(2), u(m), e(m), x_next(n), y_next(n);
  r << 0.1, 0.05;
  for (Index k = 0; k < N; ++k) {
    e = o.excitation_std * t::normal_matrix(rng, m, 1);
    u = -p.K * y + e;
    x_next = p.A * x + p.B * u;
    y_next = x_next + o.noise_std * t::normal_matrix(rng, n, 1);
    r_next = p.F * r;
    id.observe(y, u, y_next, r, r_next, e);
    x = x_next;
    y = y_next;
    r = r_next;
  }
}

MatrixXd ab(const UncertainModel& m) {
  MatrixXd M(m.A.rows(), m.A.cols() + m.B.cols());
  M << m.A, m.B;
  return M;
}
MatrixXd dab(const UncertainModel& m) {
  MatrixXd M(m.dA.rows(), m.dA.cols() + m.dB.cols());
  M << m.dA, m.dB;
  return M;
}

IdentifierOptions options(Estimator e) {
  IdentifierOptions o;
  o.estimator = e;
  o.bound = BoundType::kNormal;
  o.lambda = 3.0;
  o.sample_factor = 2.0;
  return o;
}

}  // namespace

TEST_CASE("instrumental: noise-free closed loop gives the true [A B] and F", "[sysid]") {
  Rng rng(1701);
  for (int trial = 0; trial < 5; ++trial) {
    const Plant p = generated_plant(rng);
    const Index n = p.A.rows(), m = p.B.cols();
    InstrumentalIdentifier id(options(Estimator::kInstrumental), n, m, 2, m);
    run_closed_loop(p, 400, rng, Noisy{0.0, 1.0}, id);
    REQUIRE(id.model().valid);
    MatrixXd truth(n, n + m);
    truth << p.A, p.B;
    INFO("trial " << trial << ", n = " << n << ", m = " << m);
    CHECK(t::rel_diff(ab(id.model()), truth) < kExactTol);
    CHECK(t::rel_diff(id.model().F, p.F) < kExactTol);
    CHECK(id.failed_solves() == 0);
  }
}

TEST_CASE("instrumental: consistent under measurement noise and feedback, least squares is not",
          "[sysid]") {
  // σ_v = 0.02 on states of O(0.1–1): least squares' errors-in-variables bias is many of its
  // standard deviations after 2·10⁴ samples.
  const Noisy noisy{0.02, 1.0};
  Rng rng(4242);
  int params = 0, ls_outside = 0, iv_outside = 0;
  double iv_err_short = 0.0, iv_err_long = 0.0;
  for (int trial = 0; trial < 10; ++trial) {
    const Plant p = generated_plant(rng);
    const Index n = p.A.rows(), m = p.B.cols();
    MatrixXd truth(n, n + m);
    truth << p.A, p.B;
    const std::uint64_t seed = 1000 + static_cast<std::uint64_t>(trial);
    // Least squares and the instrumental estimator on the same data (same seed).
    LeastSquaresIdentifier ls(options(Estimator::kLeastSquares), n, m, 2);
    InstrumentalIdentifier iv(options(Estimator::kInstrumental), n, m, 2, m);
    Rng data_ls(seed), data_iv(seed);
    run_closed_loop(p, 20000, data_ls, noisy, ls);
    run_closed_loop(p, 20000, data_iv, noisy, iv);
    REQUIRE(ls.model().valid);
    REQUIRE(iv.model().valid);
    const MatrixXd ls_err = (ab(ls.model()) - truth).cwiseAbs();
    const MatrixXd iv_err = (ab(iv.model()) - truth).cwiseAbs();
    params += static_cast<int>(truth.size());
    ls_outside += static_cast<int>((ls_err.array() > dab(ls.model()).array()).count());
    iv_outside += static_cast<int>((iv_err.array() > dab(iv.model()).array()).count());
    // Error in units of the truth's scale at N = 2500 and N = 40000 (16×: 1/4 if consistent).
    for (const Index N : {Index{2500}, Index{40000}}) {
      InstrumentalIdentifier run(options(Estimator::kInstrumental), n, m, 2, m);
      Rng data(seed + 77);
      run_closed_loop(p, N, data, noisy, run);
      REQUIRE(run.model().valid);
      (N == 2500 ? iv_err_short : iv_err_long) += t::rel_diff(ab(run.model()), truth);
    }
  }
  INFO("parameters " << params << ": outside the least-squares bounds " << ls_outside
                     << ", outside the instrumental bounds " << iv_outside
                     << "; instrumental error N = 2500: " << iv_err_short / 10
                     << ", N = 40000: " << iv_err_long / 10);
  CHECK(ls_outside >= params / 5);   // biased: the truth outside for many parameters
  CHECK(iv_outside <= params / 20);  // >= 95 % covered
  CHECK(iv_err_long < 0.5 * iv_err_short);
}

TEST_CASE("instrumental: delayed instruments alone do not identify B under fixed feedback",
          "[sysid]") {
  // With u_k = −K y_k + e_k every instrument from the past predicts u_k as −K ŷ_k: E[z φᵀ] has
  // rank n. Without the excitation among the instruments the bounds on [A B] are far wider than
  // with it (the solve is near singular or rejected).
  Rng rng(99);
  const Plant p = generated_plant(rng);
  const Index n = p.A.rows(), m = p.B.cols();
  InstrumentalIdentifier with_e(options(Estimator::kInstrumental), n, m, 2, m);
  InstrumentalIdentifier without_e(options(Estimator::kInstrumental), n, m, 2, 0);
  struct NoExogenous {
    InstrumentalIdentifier& id;
    void observe(const VectorXd& y, const VectorXd& u, const VectorXd& y1, const VectorXd& r,
                 const VectorXd& r1, const VectorXd&) {
      id.observe(y, u, y1, r, r1, VectorXd());
    }
  } wrapped{without_e};
  Rng a(5), b(5);
  run_closed_loop(p, 20000, a, Noisy{0.02, 1.0}, with_e);
  run_closed_loop(p, 20000, b, Noisy{0.02, 1.0}, wrapped);
  REQUIRE(with_e.model().valid);
  const double narrow = dab(with_e.model()).maxCoeff();
  INFO("largest half-width with e_k " << narrow);
  if (without_e.model().valid) {
    INFO("without: " << dab(without_e.model()).maxCoeff());
    CHECK(dab(without_e.model()).maxCoeff() > 10.0 * narrow);
  } else {
    CHECK(without_e.failed_solves() > 0);
  }
}

TEST_CASE("instrumental: rejected samples break the lag chain; reset; invalid options", "[sysid]") {
  Rng rng(7);
  const Plant p = generated_plant(rng);
  const Index n = p.A.rows(), m = p.B.cols();
  InstrumentalIdentifier id(options(Estimator::kInstrumental), n, m, 2, m);
  VectorXd bad = VectorXd::Zero(n);
  bad(0) = std::nan("");
  const VectorXd r = VectorXd::Ones(2), u = VectorXd::Zero(m);
  CHECK_FALSE(id.observe(bad, u, bad, r, r, u));
  CHECK(id.rejected_samples() == 1);
  run_closed_loop(p, 400, rng, Noisy{0.0, 1.0}, id);
  REQUIRE(id.model().valid);
  // 400 samples, each chained to the one before except the first.
  CHECK(id.effective_samples() == 399.0);
  id.reset();
  CHECK_FALSE(id.model().valid);
  CHECK(id.model().samples == 0);
  CHECK(id.effective_samples() == 0.0);
  CHECK_THROWS_AS(id.observe(VectorXd::Zero(n + 1), u, VectorXd::Zero(n), r, r, u),
                  std::invalid_argument);
  CHECK_THROWS_AS(id.observe(VectorXd::Zero(n), u, VectorXd::Zero(n), r, r, VectorXd()),
                  std::invalid_argument);

  IdentifierOptions sliding = options(Estimator::kInstrumental);
  sliding.window = scl::sysid::Window::kSliding;
  std::string why;
  CHECK_FALSE(sliding.is_valid(&why));
  CHECK(why.find("window") != std::string::npos);
  CHECK_THROWS_AS(InstrumentalIdentifier(sliding, 2, 1, 2, 1), std::invalid_argument);
  IdentifierOptions forgetting = options(Estimator::kInstrumental);
  forgetting.window = scl::sysid::Window::kForgetting;
  CHECK_THROWS_AS(InstrumentalIdentifier(forgetting, 2, 1, 2, 1), std::invalid_argument);
  CHECK_THROWS_AS(InstrumentalIdentifier(options(Estimator::kInstrumental), 2, 1, 2, -1),
                  std::invalid_argument);
  // make_identifier picks by options.estimator.
  auto any = scl::sysid::make_identifier(options(Estimator::kInstrumental), 2, 1, 2, 1);
  CHECK(dynamic_cast<InstrumentalIdentifier*>(any.get()) != nullptr);
  auto lsq = scl::sysid::make_identifier(options(Estimator::kLeastSquares), 2, 1, 2, 1);
  CHECK(dynamic_cast<LeastSquaresIdentifier*>(lsq.get()) != nullptr);
}
