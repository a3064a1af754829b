#include "agent/q_learner.hpp"

#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <vector>

#include "common/rng.hpp"
#include "linalg/dare.hpp"

using namespace scl;
using namespace scl::agent;

namespace {
// Exact-arithmetic identities evaluated in double: agreement limited by rounding of O(1) sums.
constexpr double kIdentityTol = 1e-10;
// One least-squares epoch against its closed form; the regressor is well conditioned here.
constexpr double kEpochTol = 1e-7;

Eigen::MatrixXd random_matrix(Rng& rng, Eigen::Index r, Eigen::Index c, double scale = 1.0) {
  Eigen::MatrixXd M(r, c);
  for (Eigen::Index i = 0; i < r; ++i)
    for (Eigen::Index j = 0; j < c; ++j) M(i, j) = scale * rng.normal();
  return M;
}

Eigen::MatrixXd random_spd(Rng& rng, Eigen::Index d) {
  const Eigen::MatrixXd M = random_matrix(rng, d, d);
  return M * M.transpose() + Eigen::MatrixXd::Identity(d, d);
}

// Model-based VI/PI operator on H for x+ = T x + B u, cost xᵀQ1x + uᵀRu, policy K.
Eigen::MatrixXd closed_loop_map(const Eigen::MatrixXd& T, const Eigen::MatrixXd& B,
                                const Eigen::MatrixXd& K) {
  const Eigen::Index nx = T.rows(), m = B.cols();
  Eigen::MatrixXd M(nx + m, nx + m);
  M.topRows(nx) << T, B;
  M.bottomRows(m) << -K * T, -K * B;
  return M;
}
}  // namespace

TEST_CASE("features and unpack give Z'HZ", "[agent]") {
  Rng rng(3);
  const Eigen::Index d = 6;
  const Eigen::MatrixXd H = random_spd(rng, d);
  Eigen::VectorXd h(feature_count(d));
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = i; j < d; ++j) h(k++) = H(i, j);
  Eigen::MatrixXd H2(d, d);
  unpack(h, H2);
  CHECK((H2 - H).norm() < kIdentityTol);
  for (int trial = 0; trial < 10; ++trial) {
    Eigen::VectorXd Z = random_matrix(rng, d, 1);
    Eigen::VectorXd phi(feature_count(d));
    features(Z, phi);
    CHECK(std::abs(phi.dot(h) - Z.dot(H * Z)) < kIdentityTol * (1 + std::abs(Z.dot(H * Z))));
  }
}

TEST_CASE("one noise-free VI epoch equals the model-based VI step", "[agent]") {
  Rng rng(11);
  const Eigen::Index nx = 4, m = 2;
  const double gamma = 0.8;
  const Eigen::MatrixXd T = random_matrix(rng, nx, nx, 0.4);
  const Eigen::MatrixXd B = random_matrix(rng, nx, m);
  const Eigen::MatrixXd Q1 = random_spd(rng, nx);
  const Eigen::MatrixXd R = random_spd(rng, m);
  const Eigen::MatrixXd H0 = random_spd(rng, nx + m);

  for (const auto alg : {Algorithm::kValueIteration, Algorithm::kPolicyIteration}) {
    LearnerOptions opt;
    opt.estimator = Estimator::kEpoch;
    opt.algorithm = alg;
    opt.sample_factor = 3;
    QLearner learner(opt, nx, m, gamma, H0);
    const Eigen::MatrixXd K0 = learner.K();
    UpdateOutcome out;
    for (Eigen::Index k = 0; k < learner.epoch_length(); ++k) {
      const Eigen::VectorXd X = random_matrix(rng, nx, 1);
      const Eigen::VectorXd u = -K0 * X + random_matrix(rng, m, 1);
      const double c = X.dot(Q1 * X) + u.dot(R * u);
      const Eigen::VectorXd Xn = T * X + B * u;
      out = learner.observe(X, u, c, Xn);
      if (k + 1 < learner.epoch_length()) REQUIRE_FALSE(out.attempted());
    }
    REQUIRE(out.updated());
    Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(nx + m, nx + m);
    Phi.topLeftCorner(nx, nx) = Q1;
    Phi.bottomRightCorner(m, m) = R;
    const Eigen::MatrixXd M = closed_loop_map(T, B, K0);
    Eigen::MatrixXd expected;
    if (alg == Algorithm::kValueIteration) {
      expected = Phi + gamma * M.transpose() * H0 * M;
    } else {
      // Policy evaluation: H = Phi + γ MᵀHM, solved by vectorisation.
      const Eigen::Index d = nx + m;
      const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(d * d, d * d);
      Eigen::MatrixXd kron(d * d, d * d);
      for (Eigen::Index i = 0; i < d; ++i)
        for (Eigen::Index j = 0; j < d; ++j) kron.block(i * d, j * d, d, d) = M(i, j) * M;
      // vec(MᵀHM) = (Mᵀ ⊗ Mᵀ) vec(H) in column-major vec.
      const Eigen::MatrixXd Mt = M.transpose();
      for (Eigen::Index i = 0; i < d; ++i)
        for (Eigen::Index j = 0; j < d; ++j) kron.block(i * d, j * d, d, d) = Mt(i, j) * Mt;
      const Eigen::VectorXd vecPhi = Eigen::Map<const Eigen::VectorXd>(Phi.data(), d * d);
      const Eigen::VectorXd vecH = (I - gamma * kron).lu().solve(vecPhi);
      expected = Eigen::Map<const Eigen::MatrixXd>(vecH.data(), d, d);
    }
    INFO("algorithm " << static_cast<int>(alg));
    CHECK((learner.H() - expected).norm() / expected.norm() < kEpochTol);
    const Eigen::MatrixXd K1 = expected.bottomRightCorner(m, m).ldlt().solve(expected.bottomLeftCorner(m, nx));
    CHECK((learner.K() - K1).norm() / K1.norm() < kEpochTol);
  }
}

TEST_CASE("an epoch without excitation is rejected and the kernel kept", "[agent]") {
  const Eigen::Index nx = 3, m = 1;
  Rng rng(5);
  const Eigen::MatrixXd T = random_matrix(rng, nx, nx, 0.3);
  const Eigen::MatrixXd B = random_matrix(rng, nx, m);
  const Eigen::MatrixXd H0 = Eigen::MatrixXd::Identity(nx + m, nx + m) * 2.0 +
                             Eigen::MatrixXd::Constant(nx + m, nx + m, 0.1);
  LearnerOptions opt;
  opt.estimator = Estimator::kEpoch;
  QLearner learner(opt, nx, m, 0.8, H0);
  Eigen::VectorXd X = random_matrix(rng, nx, 1);
  UpdateOutcome out;
  Eigen::VectorXd u(m);
  for (Eigen::Index k = 0; k < learner.epoch_length(); ++k) {
    learner.act(X, u);  // pure policy action: Z lies in an nx-dimensional subspace
    const Eigen::VectorXd Xn = T * X + B * u;
    out = learner.observe(X, u, X.squaredNorm(), Xn);
    X = Xn + random_matrix(rng, nx, 1);  // keep the state itself rich
  }
  REQUIRE(out.attempted());
  CHECK(out.status == UpdateStatus::kRankDeficient);
  CHECK(learner.H() == H0);
  CHECK(learner.K().allFinite());
}

TEST_CASE("non-finite data are rejected, not propagated", "[agent]") {
  const Eigen::Index nx = 2, m = 1;
  const Eigen::MatrixXd H0 = Eigen::MatrixXd::Identity(3, 3);
  LearnerOptions opt;
  opt.estimator = Estimator::kEpoch;
  QLearner learner(opt, nx, m, 0.8, H0);
  Rng rng(9);
  UpdateOutcome out;
  for (Eigen::Index k = 0; k < learner.epoch_length(); ++k) {
    Eigen::VectorXd X = random_matrix(rng, nx, 1);
    if (k == 3) X(0) = std::nan("");
    const Eigen::VectorXd u = random_matrix(rng, m, 1);
    out = learner.observe(X, u, 1.0, X);
  }
  CHECK(out.status == UpdateStatus::kNonFinite);
  CHECK(learner.H() == H0);
}

TEST_CASE("the constant feature absorbs a constant cost offset exactly", "[agent]") {
  Rng rng(21);
  const Eigen::Index nx = 3, m = 1;
  const double gamma = 0.8, offset = 5.0;
  const Eigen::MatrixXd T = random_matrix(rng, nx, nx, 0.4);
  const Eigen::MatrixXd B = random_matrix(rng, nx, m);
  const Eigen::MatrixXd Q1 = random_spd(rng, nx);
  const Eigen::MatrixXd R = random_spd(rng, m);
  const Eigen::MatrixXd H0 = random_spd(rng, nx + m);
  for (bool constant : {true, false}) {
    LearnerOptions opt;
    opt.estimator = Estimator::kEpoch;
    opt.sample_factor = 3;
    opt.constant_feature = constant;
    QLearner learner(opt, nx, m, gamma, H0);
    const Eigen::MatrixXd K0 = learner.K();
    for (Eigen::Index k = 0; k < learner.epoch_length(); ++k) {
      const Eigen::VectorXd X = random_matrix(rng, nx, 1);
      const Eigen::VectorXd u = -K0 * X + random_matrix(rng, m, 1);
      learner.observe(X, u, X.dot(Q1 * X) + u.dot(R * u) + offset, T * X + B * u);
    }
    Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(nx + m, nx + m);
    Phi.topLeftCorner(nx, nx) = Q1;
    Phi.bottomRightCorner(m, m) = R;
    const Eigen::MatrixXd M = closed_loop_map(T, B, K0);
    const Eigen::MatrixXd expected = Phi + gamma * M.transpose() * H0 * M;
    const double err = (learner.H() - expected).norm() / expected.norm();
    INFO("constant feature " << constant << ": relative error " << err);
    if (constant) CHECK(err < kEpochTol);
    else CHECK(err > 1e-6);  // the offset is forced into H
  }
}

namespace {
// Model-based H of one VI step from H0 (vi) or of policy evaluation of K0 (pi).
Eigen::MatrixXd model_step(Algorithm alg, const Eigen::MatrixXd& T, const Eigen::MatrixXd& B,
                           const Eigen::MatrixXd& Q1, const Eigen::MatrixXd& R,
                           const Eigen::MatrixXd& K0, const Eigen::MatrixXd& H0, double gamma) {
  const Eigen::Index nx = T.rows(), m = B.cols(), d = nx + m;
  Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(d, d);
  Phi.topLeftCorner(nx, nx) = Q1;
  Phi.bottomRightCorner(m, m) = R;
  const Eigen::MatrixXd M = closed_loop_map(T, B, K0);
  if (alg == Algorithm::kValueIteration) return Phi + gamma * M.transpose() * H0 * M;
  Eigen::MatrixXd H = Phi;  // fixed point of H = Phi + γ MᵀHM (ρ(M)²γ < 1 here)
  for (int i = 0; i < 2000; ++i) H = Phi + gamma * M.transpose() * H * M;
  return H;
}

// A kernel whose gain K = H_uu⁻¹ H_uX is small, so the closed loop of a contracting T is stable.
Eigen::MatrixXd small_gain_kernel(Rng& rng, Eigen::Index nx, Eigen::Index m) {
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(nx + m, nx + m);
  H.topLeftCorner(nx, nx) = random_spd(rng, nx);
  H.bottomRightCorner(m, m) = random_spd(rng, m);
  H.bottomLeftCorner(m, nx) = random_matrix(rng, m, nx, 0.1);
  H.topRightCorner(nx, m) = H.bottomLeftCorner(m, nx).transpose();
  return H;
}

// A chained trajectory of x+ = T x + B u, u = −K0 y + e, measured y = x + ν; feeds the learner
// until its first update and returns the outcome.
UpdateOutcome feed_trajectory(QLearner& learner, Rng& rng, const Eigen::MatrixXd& T,
                              const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q1,
                              const Eigen::MatrixXd& R, double noise, std::int64_t steps) {
  const Eigen::Index nx = T.rows(), m = B.cols();
  Eigen::VectorXd x = random_matrix(rng, nx, 1);
  Eigen::VectorXd y = x + noise * random_matrix(rng, nx, 1);
  Eigen::VectorXd u(m);
  UpdateOutcome last;
  for (std::int64_t k = 0; k < steps; ++k) {
    learner.act(y, u);
    u += random_matrix(rng, m, 1);
    const double c = y.dot(Q1 * y) + u.dot(R * u);
    x = T * x + B * u;
    const Eigen::VectorXd y_next = x + noise * random_matrix(rng, nx, 1);
    const UpdateOutcome out = learner.observe(y, u, c, y_next);
    if (out.attempted()) last = out;
    y = y_next;
  }
  return last;
}
}  // namespace

TEST_CASE("all-data estimator, noise-free: each update is the exact VI step / policy evaluation",
          "[agent]") {
  Rng rng(31);
  const Eigen::Index nx = 4, m = 2;
  const double gamma = 0.8;
  const Eigen::MatrixXd T = random_matrix(rng, nx, nx, 0.3);
  const Eigen::MatrixXd B = random_matrix(rng, nx, m);
  const Eigen::MatrixXd Q1 = random_spd(rng, nx);
  const Eigen::MatrixXd R = random_spd(rng, m);
  const Eigen::MatrixXd H0 = small_gain_kernel(rng, nx, m);
  for (const auto alg : {Algorithm::kValueIteration, Algorithm::kPolicyIteration})
    for (const auto ins : {Instrument::kLagged, Instrument::kNone, Instrument::kLagged2sls}) {
      LearnerOptions opt;
      opt.algorithm = alg;
      opt.instrument = ins;
      opt.sample_factor = 3;
      opt.sweeps = 1;  // one VI step per update (`auto` sweeps to the fixed point: below)
      QLearner learner(opt, nx, m, gamma, H0);
      const Eigen::MatrixXd K0 = learner.K();
      const UpdateOutcome out =
          feed_trajectory(learner, rng, T, B, Q1, R, 0.0, learner.epoch_length());
      INFO("algorithm " << static_cast<int>(alg) << " instrument " << static_cast<int>(ins) << " status " << to_string(out.status) << " cond " << out.condition << " rank " << out.rank);
      REQUIRE(out.updated());
      CHECK(learner.samples() == learner.epoch_length() - (ins == Instrument::kNone ? 0 : 1));
      const Eigen::MatrixXd expected = model_step(alg, T, B, Q1, R, K0, H0, gamma);
      CHECK((learner.H() - expected).norm() / expected.norm() < kEpochTol);
      const Eigen::MatrixXd K1 =
          expected.bottomRightCorner(m, m).ldlt().solve(expected.bottomLeftCorner(m, nx));
      CHECK((learner.K() - K1).norm() / K1.norm() < kEpochTol);
    }
}

TEST_CASE("all-data estimator under measurement noise: the lagged instruments are consistent, "
          "least squares is biased", "[agent]") {
  // Policy evaluation of K0 (one PI update) from 100 000 transitions with measurement noise of
  // 20 % of the state's scale, against the true Q-function of K0, on 7 generated plants: the
  // instrumental estimate's gain is close, least squares on the same data is biased away
  // (errors in variables). Median over the plants.
  const Eigen::Index nx = 3, m = 1;
  const double gamma = 0.9, sigma = 0.2;
  std::vector<double> err_iv, err_ls, err_2sls;
  for (std::uint64_t plant = 0; plant < 7; ++plant) {
    Rng plant_rng(100 + plant);
    // Spectral radius 0.7 and a gain K0 of 0.1 scale: the trajectory stays bounded.
    Eigen::MatrixXd T = random_matrix(plant_rng, nx, nx);
    T *= 0.7 / T.eigenvalues().cwiseAbs().maxCoeff();
    const Eigen::MatrixXd B = random_matrix(plant_rng, nx, m);
    const Eigen::MatrixXd Q1 = Eigen::MatrixXd::Identity(nx, nx);
    const Eigen::MatrixXd R = Eigen::MatrixXd::Identity(m, m);
    const Eigen::MatrixXd H0 = small_gain_kernel(plant_rng, nx, m);
    for (const auto ins : {Instrument::kLagged, Instrument::kNone, Instrument::kLagged2sls}) {
      LearnerOptions opt;
      opt.algorithm = Algorithm::kPolicyIteration;
      opt.instrument = ins;
      opt.sample_factor = 10000;  // one update after 100 000 steps
      QLearner learner(opt, nx, m, gamma, H0);
      const Eigen::MatrixXd K0 = learner.K();
      Rng rng(200 + plant);
      const UpdateOutcome out =
          feed_trajectory(learner, rng, T, B, Q1, R, sigma, learner.epoch_length());
      INFO("plant " << plant << ": " << to_string(out.status));
      REQUIRE(out.updated());
      const Eigen::MatrixXd expected =
          model_step(Algorithm::kPolicyIteration, T, B, Q1, R, K0, H0, gamma);
      const Eigen::MatrixXd K1 =
          expected.bottomRightCorner(m, m).ldlt().solve(expected.bottomLeftCorner(m, nx));
      (ins == Instrument::kLagged ? err_iv : ins == Instrument::kNone ? err_ls : err_2sls)
          .push_back((learner.K() - K1).norm() / K1.norm());
    }
  }
  std::sort(err_iv.begin(), err_iv.end());
  std::sort(err_ls.begin(), err_ls.end());
  std::sort(err_2sls.begin(), err_2sls.end());
  INFO("median gain error: instrumental " << err_iv[3] << ", 2SLS " << err_2sls[3]
                                          << ", least squares " << err_ls[3]);
  CHECK(err_iv[3] < 0.05);
  CHECK(err_2sls[3] < 0.05);
  CHECK(err_ls[3] > 2 * err_iv[3]);
  CHECK(err_ls[3] > 2 * err_2sls[3]);
}

TEST_CASE("all-data estimator: a reset trajectory and non-finite samples are left out",
          "[agent]") {
  const Eigen::Index nx = 2, m = 1;
  LearnerOptions opt;
  opt.sample_factor = 2;
  opt.instrument = Instrument::kLagged;
  QLearner learner(opt, nx, m, 0.8, Eigen::MatrixXd::Identity(3, 3));
  Rng rng(9);
  Eigen::VectorXd X = random_matrix(rng, nx, 1);
  for (int k = 0; k < 5; ++k) {
    Eigen::VectorXd Xn = random_matrix(rng, nx, 1);
    if (k == 2) Xn(0) = std::nan("");
    learner.observe(X, random_matrix(rng, m, 1), 1.0, Xn);
    X = Xn;
  }
  // Steps 1 (chained), 2 (X' NaN: left out), 3 (X NaN), 4 (no finite predecessor): one sample.
  CHECK(learner.samples() == 1);
  learner.observe(random_matrix(rng, nx, 1), random_matrix(rng, m, 1), 1.0, X);  // a reset
  CHECK(learner.samples() == 1);
}

TEST_CASE("all-data least squares, noise-free, sweeps auto: one update reaches the optimum",
          "[agent]") {
  // On noise-free data the statistics determine the Bellman operator, so VI iterated on them
  // (sweeps: auto) converges in one update to H* of the data's model, the discounted DARE's;
  // under measurement noise the same learner takes one sweep per update (the residual gate).
  Rng rng(41);
  const Eigen::Index nx = 4, m = 2;
  const double gamma = 0.9;
  const Eigen::MatrixXd T = random_matrix(rng, nx, nx, 0.4);
  const Eigen::MatrixXd B = random_matrix(rng, nx, m);
  const Eigen::MatrixXd Q1 = random_spd(rng, nx);
  const Eigen::MatrixXd R = random_spd(rng, m);
  const Eigen::MatrixXd H0 = small_gain_kernel(rng, nx, m);
  const double sg = std::sqrt(gamma);
  const linalg::DareResult dare = linalg::solve_dare(sg * T, sg * B, Q1, R);
  REQUIRE(dare.ok());
  const Eigen::MatrixXd& P = dare.X;
  Eigen::MatrixXd H_star(nx + m, nx + m);
  H_star.topLeftCorner(nx, nx) = Q1 + gamma * T.transpose() * P * T;
  H_star.topRightCorner(nx, m) = gamma * T.transpose() * P * B;
  H_star.bottomLeftCorner(m, nx) = H_star.topRightCorner(nx, m).transpose();
  H_star.bottomRightCorner(m, m) = R + gamma * B.transpose() * P * B;
  for (const double noise : {0.0, 0.05}) {
    LearnerOptions opt;
    opt.sample_factor = 3;
    QLearner learner(opt, nx, m, gamma, H0);
    const UpdateOutcome out = feed_trajectory(learner, rng, T, B, Q1, R, noise, learner.epoch_length());
    INFO("noise " << noise << ": " << to_string(out.status) << ", " << out.sweeps << " sweeps");
    REQUIRE(out.updated());
    if (noise == 0.0) {
      CHECK(out.sweeps > 1);
      CHECK(out.sweeps < kAutoSweeps);  // stopped at the tolerance
      CHECK((learner.H() - H_star).norm() / H_star.norm() < 1e-9);
    } else {
      CHECK(out.sweeps == 1);
    }
  }
}

TEST_CASE("all-data estimator: the AVX2 builds of the fold and of the instrumental sums give the "
          "default builds' kernel bit for bit",
          "[agent]") {
  // Full 32-row blocks are folded (least squares) or added to the sums (instrumental variants)
  // by the AVX2 build where the CPU has it; the fold's sums are written in four fixed lanes and
  // the instrumental sums are elementwise, so both builds must agree exactly, noise-free and
  // noisy, with and without forgetting, over many blocks and updates (a result may not depend
  // on the machine that computed it).
  if (!QLearner::avx2_available()) {
    WARN("no AVX2 on this CPU: nothing to compare");
    return;
  }
  const Eigen::Index nx = 5, m = 2;
  const double gamma = 0.95;
  for (const Instrument instrument : {Instrument::kNone, Instrument::kLagged, Instrument::kLagged2sls})
  for (const double forgetting : {1.0, 0.999})
  for (const double noise : {0.0, 0.05}) {
    Rng setup(77);
    const Eigen::MatrixXd T = random_matrix(setup, nx, nx, 0.35);
    const Eigen::MatrixXd B = random_matrix(setup, nx, m);
    const Eigen::MatrixXd Q1 = random_spd(setup, nx);
    const Eigen::MatrixXd R = random_spd(setup, m);
    const Eigen::MatrixXd H0 = small_gain_kernel(setup, nx, m);
    LearnerOptions opt;
    opt.sweeps = 1;
    opt.instrument = instrument;
    opt.forgetting = forgetting;
    QLearner wide(opt, nx, m, gamma, H0), narrow(opt, nx, m, gamma, H0);
    REQUIRE(wide.wide_vectors());
    narrow.set_wide_vectors(false);
    REQUIRE(!narrow.wide_vectors());
    Rng a(5), b(5);
    int updates = 0;
    for (int round = 0; round < 6; ++round) {
      const std::int64_t steps = 7 * wide.epoch_length() + 13;  // partial blocks at the solves
      const UpdateOutcome ow = feed_trajectory(wide, a, T, B, Q1, R, noise, steps);
      const UpdateOutcome on = feed_trajectory(narrow, b, T, B, Q1, R, noise, steps);
      INFO("instrument " << static_cast<int>(instrument) << ", forgetting " << forgetting
                         << ", noise " << noise << ", round " << round);
      REQUIRE(ow.attempted());
      CHECK(on.status == ow.status);
      CHECK((wide.H().array() == narrow.H().array()).all());
      CHECK((wide.K().array() == narrow.K().array()).all());
      ++updates;
    }
    CHECK(updates == 6);
  }
}
