#include "agent/q_learner.hpp"

#include <catch2/catch.hpp>
#include <cmath>

#include "common/rng.hpp"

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
  QLearner learner(LearnerOptions{}, nx, m, 0.8, H0);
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
  QLearner learner(LearnerOptions{}, nx, m, 0.8, H0);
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
