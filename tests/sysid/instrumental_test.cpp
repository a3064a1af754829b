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

namespace {

using LMatrix = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using LVector = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

// (2) and (3) of instrumental_identifier.hpp in long double, straight from their definitions: the
// sums over chained samples and over consecutive pairs kept as plain matrices, S_zz⁻¹ and M⁻¹ by
// LU, the instruments without data left out. The identifier's solve (square-root factors, H
// S_zz Hᵀ = M⁻¹ less the runs' ends in place of P00 and P11) is checked against it.
class Reference2sls {
 public:
  Reference2sls(Index n, Index m, Index e, double multiplier)
      : n_(n), m_(m), e_(e), q_(n + m), l_(n + m + e), mult_(multiplier) {
    szz_ = LMatrix::Zero(l_, l_);
    szw_ = LMatrix::Zero(l_, q_ + n_);
    p00_ = p10_ = p11_ = LMatrix::Zero(l_, l_);
    w1_ = LMatrix::Zero(q_ + n_, q_ + n_);
  }

  void observe(const VectorXd& x, const VectorXd& u, const VectorXd& x_next, const VectorXd& e) {
    if (!x.allFinite() || !u.allFinite() || !x_next.allFinite() || !e.allFinite()) {
      have_phi_ = have_prev_ = false;
      return;
    }
    const bool chained = have_phi_ && x == x_next_prev_;
    if (!chained) have_prev_ = false;
    if (chained) {
      LVector z(l_), w(q_ + n_);
      z << phi_prev_, e.cast<long double>();
      w << x.cast<long double>(), u.cast<long double>(), x_next.cast<long double>();
      szz_ += z * z.transpose();
      szw_ += z * w.transpose();
      ++count_;
      if (have_prev_) {
        p00_ += z_prev_ * z_prev_.transpose();
        p10_ += z * z_prev_.transpose();
        p11_ += z * z.transpose();
        w1_ += w * w_prev_.transpose();
        ++pairs_;
      }
      z_prev_ = z;
      w_prev_ = w;
      have_prev_ = true;
    }
    phi_prev_.resize(q_);
    phi_prev_ << x.cast<long double>(), u.cast<long double>();
    x_next_prev_ = x_next;
    have_phi_ = true;
  }

  // [A B], [dA dB].
  void solve(MatrixXd& theta, MatrixXd& width) const {
    std::vector<Index> act;
    for (Index i = 0; i < l_; ++i)
      if (szz_(i, i) != 0.0L) act.push_back(i);
    const Index a = static_cast<Index>(act.size());
    LMatrix Szz(a, a), Szphi(a, q_), Szy(a, n_), P00(a, a), P10(a, a), P11(a, a);
    for (Index i = 0; i < a; ++i) {
      for (Index j = 0; j < a; ++j) {
        Szz(i, j) = szz_(act[i], act[j]);
        P00(i, j) = p00_(act[i], act[j]);
        P10(i, j) = p10_(act[i], act[j]);
        P11(i, j) = p11_(act[i], act[j]);
      }
      Szphi.row(i) = szw_.row(act[i]).head(q_);
      Szy.row(i) = szw_.row(act[i]).tail(n_);
    }
    const LMatrix SzzInv = Szz.fullPivLu().inverse();
    const LMatrix M = Szphi.transpose() * SzzInv * Szphi;
    const LMatrix H = M.fullPivLu().inverse() * Szphi.transpose() * SzzInv;
    const LMatrix ThetaT = H * Szy;  // q × n
    LMatrix c(n_, q_ + n_);
    c << -ThetaT.transpose(), LMatrix::Identity(n_, n_);
    const LMatrix G1 = c * w1_ * c.transpose();
    const long double dof1 = std::max<long double>(1.0L, pairs_ - q_);
    LVector s(n_);
    for (Index j = 0; j < n_; ++j) {
      const LVector aj = ThetaT.row(j).head(n_).transpose();
      const long double aa = aj.squaredNorm();
      s(j) = aa > 0.0L ? std::max(0.0L, -aj.dot(G1.col(j)) / (aa * dof1)) : 0.0L;
    }
    const LVector d00 = (H * P00 * H.transpose()).diagonal();
    const LVector d10 = (H * P10 * H.transpose()).diagonal();
    const LVector d11 = (H * P11 * H.transpose()).diagonal();
    theta = ThetaT.transpose().cast<double>();
    width.resize(n_, q_);
    for (Index i = 0; i < n_; ++i) {
      const long double aii = ThetaT(i, i);
      long double off = 0.0L;
      for (Index j = 0; j < n_; ++j)
        if (j != i) off += ThetaT(j, i) * ThetaT(j, i) * s(j);
      for (Index j = 0; j < q_; ++j) {
        const long double own = d00(j) - 2.0L * aii * d10(j) + aii * aii * d11(j);
        const long double var = s(i) * std::max(0.0L, own) + off * d11(j);
        width(i, j) = static_cast<double>(mult_ * std::sqrt(std::max(0.0L, var)));
      }
    }
  }

 private:
  Index n_, m_, e_, q_, l_;
  long double mult_;
  LMatrix szz_, szw_, p00_, p10_, p11_, w1_;
  LVector phi_prev_, z_prev_, w_prev_;
  VectorXd x_next_prev_;
  bool have_phi_{false}, have_prev_{false};
  long double count_{0.0L}, pairs_{0.0L};
};

}  // namespace

TEST_CASE("instrumental: the solve equals long-double 2SLS over episodes, rejections, dead inputs",
          "[sysid]") {
  // Generated plants under noisy feedback, in episodes (a reset breaks the lag chain: a new run)
  // with rejected samples inside; 3 and 20 runs (listed, then beyond kListedRuns = 8 summed);
  // one case with an exogenous signal that is identically zero (left out of the instruments).
  // Tolerance, relative to the largest entry: 1e-10 for [A B] and 1e-9 for its half-widths
  // (measured at most 1.3e-12 and 1.8e-11 over these nine cases).
  Rng rng(4242);
  struct Case {
    Index episodes;
    bool dead_input;
  };
  for (const Case c : {Case{3, false}, Case{20, false}, Case{4, true}}) {
    for (int trial = 0; trial < 3; ++trial) {
      const Plant p = generated_plant(rng);
      const Index n = p.A.rows(), m = p.B.cols();
      IdentifierOptions o = options(Estimator::kInstrumental);
      InstrumentalIdentifier id(o, n, m, 2, m);
      Reference2sls ref(n, m, m, scl::sysid::bound_multiplier(o));
      const Index length = 1200 / c.episodes;
      VectorXd r(2), r_next(2), u(m), e(m), x_next(n), y_next(n);
      r << 0.1, 0.05;
      for (Index ep = 0; ep < c.episodes; ++ep) {
        VectorXd x = 0.3 * t::normal_matrix(rng, n, 1);
        VectorXd y = x + 0.01 * t::normal_matrix(rng, n, 1);
        for (Index k = 0; k < length; ++k) {
          e = t::normal_matrix(rng, m, 1);
          u = -p.K * y + e;
          // A dead exogenous signal: input 0 excited by a dither the identifier is not told of
          // (else u_{k−1} = −K y_{k−1} + e_{k−1} would make the instruments collinear).
          if (c.dead_input) e(0) = 0.0;
          x_next = p.A * x + p.B * u;
          y_next = x_next + 0.01 * t::normal_matrix(rng, n, 1);
          r_next = p.F * r;
          VectorXd yo = y;
          if (k == length / 2) yo(0) = std::nan("");  // rejected: the chain breaks inside
          id.observe(yo, u, y_next, r, r_next, e);
          ref.observe(yo, u, y_next, e);
          x = x_next;
          y = y_next;
          r = r_next;
        }
      }
      INFO("episodes " << c.episodes << ", dead input " << c.dead_input << ", trial " << trial
                       << ", n = " << n << ", m = " << m << ", rcond " << id.instrument_rcond()
                       << " " << id.plant_rcond() << ", failed " << id.failed_solves());
      REQUIRE(id.model().valid);
      CHECK(id.failed_solves() == 0);
      MatrixXd theta, width;
      ref.solve(theta, width);
      CHECK(t::rel_diff(ab(id.model()), theta) < 1e-10);
      const MatrixXd got = dab(id.model());
      CHECK((got - width).cwiseAbs().maxCoeff() <= 1e-9 * width.cwiseAbs().maxCoeff());
      CHECK(width.minCoeff() > 0.0);
    }
  }
}

TEST_CASE("instrumental: the AVX2 build of the solve and the sums gives the default build's bits",
          "[sysid]") {
  // Register-blocked products and column factorisations: elementwise vector arithmetic and
  // sequential sums, so a result may not depend on the machine that computed it.
  if (!InstrumentalIdentifier::avx2_available()) {
    WARN("no AVX2 on this CPU: nothing to compare");
    return;
  }
  Rng rng(99);
  for (int trial = 0; trial < 6; ++trial) {
    const Plant p = generated_plant(rng);
    const Index n = p.A.rows(), m = p.B.cols();
    InstrumentalIdentifier wide(options(Estimator::kInstrumental), n, m, 2, m);
    InstrumentalIdentifier narrow(options(Estimator::kInstrumental), n, m, 2, m);
    REQUIRE(wide.wide_vectors());
    narrow.set_wide_vectors(false);
    REQUIRE_FALSE(narrow.wide_vectors());
    // 12 episodes: the listed runs, then the summed ones.
    for (int ep = 0; ep < 12; ++ep) {
      Rng a(1000 + 17 * trial + ep), b(1000 + 17 * trial + ep);
      run_closed_loop(p, 150, a, Noisy{0.01, 1.0}, wide);
      run_closed_loop(p, 150, b, Noisy{0.01, 1.0}, narrow);
      INFO("trial " << trial << ", episode " << ep << ", n = " << n << ", m = " << m);
      REQUIRE(wide.model().valid == narrow.model().valid);
      CHECK(ab(wide.model()) == ab(narrow.model()));
      CHECK(dab(wide.model()) == dab(narrow.model()));
      CHECK(wide.noise_variance() == narrow.noise_variance());
      CHECK(wide.instrument_rcond() == narrow.instrument_rcond());
      CHECK(wide.plant_rcond() == narrow.plant_rcond());
    }
  }
}
