#include "agent/lqt_task.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "plant/mass_spring_damper.hpp"

using namespace scl;

namespace {
// The DARE is solved to ~1e-13 relative; the Bellman identity below loses a few digits to the
// 1e5 weights.
constexpr double kBellmanTol = 1e-8;

agent::LqtTask three_msd_task(std::vector<std::string> agent_inputs) {
  plant::MsdParams p;
  p.masses = {{"m1", 0.3, -1, 6}, {"m2", 0.8, 3, -1}, {"m3", 0.4, 4, 3}};
  const auto model = plant::discretise(plant::mass_spring_damper(p), 0.01);
  signal::ReferenceParams rp;
  rp.sinusoids = {{"ref", 0.1, 1.0, 0.0, 0.0}};
  const signal::Reference ref(rp, 0.01);
  agent::TaskParams tp;
  tp.errors = {{"m1.x", "", 1e5}, {"m2.x", "", 1e5}, {"m3.x", "ref", 1e5}};
  tp.agent_inputs = std::move(agent_inputs);
  tp.input_weight = {10};
  tp.discount = 0.8;
  return agent::make_lqt_task(model, ref, tp);
}
}  // namespace

TEST_CASE("LQT structure: T, B1, C1 as in thesis App. C", "[agent]") {
  const auto task = three_msd_task({"m1.f", "m2.f", "m3.f"});
  CHECK(task.n == 6);
  CHECK(task.p == 2);
  CHECK(task.d() == 11);
  CHECK(task.C1.rows() == 3);
  CHECK(task.C1(2, 2) == 1.0);   // m3.x
  CHECK(task.C1(2, 6) == -1.0);  // minus ref
  CHECK(task.B1.bottomRows(2).isZero());
  CHECK(task.Z_names().back() == "m3.f");
}

TEST_CASE("the oracle H* is the fixed point of the Bellman equation under K*", "[agent]") {
  for (const auto& inputs : std::vector<std::vector<std::string>>{{"m1.f", "m2.f", "m3.f"}, {"m3.f", "m2.f"}}) {
    const auto task = three_msd_task(inputs);
    Eigen::MatrixXd Ks;
    Eigen::MatrixXd Qx = Eigen::MatrixXd::Identity(6, 6) * 100;
    Eigen::MatrixXd Rfull = Eigen::MatrixXd::Identity(3, 3);
    REQUIRE(agent::supervisor_lqr(task, Qx, Rfull, &Ks).ok());
    const auto opt = agent::lqt_optimum(task, Ks);
    REQUIRE(opt.ok());
    const Eigen::Index nx = task.n + task.p, ma = task.m_a();
    Eigen::MatrixXd T_eff = task.T;
    if (!task.supervisor_inputs.empty()) T_eff -= task.B1_columns(task.supervisor_inputs) * Ks;
    const Eigen::MatrixXd Ba = task.B1_columns(task.agent_inputs);
    Eigen::MatrixXd M(nx + ma, nx + ma);
    M.topRows(nx) << T_eff, Ba;
    M.bottomRows(ma) << -opt.K * T_eff, -opt.K * Ba;
    Eigen::MatrixXd Phi = Eigen::MatrixXd::Zero(nx + ma, nx + ma);
    Phi.topLeftCorner(nx, nx) = task.Q1;
    Phi.bottomRightCorner(ma, ma) = task.R;
    const Eigen::MatrixXd rhs = Phi + task.gamma * M.transpose() * opt.H * M;
    CHECK((rhs - opt.H).norm() / opt.H.norm() < kBellmanTol);
    // The optimal policy stabilises the true plant.
    CHECK(agent::closed_loop_radius(task, agent::full_gain(task, opt.K, Ks)) < 1.0);
  }
}

TEST_CASE("unknown signal names are rejected", "[agent]") {
  CHECK_THROWS_AS(three_msd_task({"m4.f"}), std::invalid_argument);
}

namespace {
// The LQT optimum as solve_dare and lqt_optimum wrote it before their workspace
// (agent::LqtOptimum, linalg::DareSolver): plain Eigen expressions with their temporaries. The
// oracle of the test below, which asks for the same bits, not close values.
struct PlainOptimum {
  Eigen::MatrixXd X, K_dare, H, K;
  double residual{0.0}, radius{0.0};
};

PlainOptimum plain_optimum(const agent::LqtTask& task, const Eigen::MatrixXd& Ks) {
  PlainOptimum out;
  Eigen::MatrixXd T_eff = task.T;
  if (!task.supervisor_inputs.empty()) T_eff -= task.B1_columns(task.supervisor_inputs) * Ks;
  const Eigen::MatrixXd Ba = task.B1_columns(task.agent_inputs);
  const double sg = std::sqrt(task.gamma);
  const Eigen::MatrixXd A = sg * T_eff, B = sg * Ba;
  const Eigen::MatrixXd &Q = task.Q1, &R = task.R;
  const Eigen::Index n = A.rows();
  Eigen::LLT<Eigen::MatrixXd> R_llt(R);
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd Ak = A;
  Eigen::MatrixXd Gk = B * R_llt.solve(B.transpose());
  Gk = 0.5 * (Gk + Gk.transpose());
  Eigen::MatrixXd Hk = Q;
  for (int it = 0; it < linalg::DareOptions{}.max_iterations; ++it) {
    Eigen::PartialPivLU<Eigen::MatrixXd> W(I + Gk * Hk);
    const Eigen::MatrixXd WinvA = W.solve(Ak);
    const Eigen::MatrixXd WinvG = W.solve(Gk);
    Eigen::MatrixXd H_next = Hk + Ak.transpose() * Hk * WinvA;
    Eigen::MatrixXd G_next = Gk + Ak * WinvG * Ak.transpose();
    Eigen::MatrixXd A_next = Ak * WinvA;
    H_next = 0.5 * (H_next + H_next.transpose());
    G_next = 0.5 * (G_next + G_next.transpose());
    const double change = (H_next - Hk).norm() / std::max(1.0, H_next.norm());
    Hk = std::move(H_next);
    Gk = std::move(G_next);
    Ak = std::move(A_next);
    if (change <= linalg::DareOptions{}.tolerance) break;
  }
  out.X = Hk;
  const Eigen::MatrixXd S = R + B.transpose() * Hk * B;
  out.K_dare = S.ldlt().solve(B.transpose() * Hk * A);
  out.residual = linalg::dare_residual(A, B, Q, R, Hk);
  out.radius = linalg::spectral_radius(A - B * out.K_dare);
  const Eigen::MatrixXd& P = out.X;
  const Eigen::Index nx = task.n + task.p;
  const Eigen::Index ma = task.m_a();
  out.H.resize(nx + ma, nx + ma);
  out.H.topLeftCorner(nx, nx) = task.Q1 + task.gamma * T_eff.transpose() * P * T_eff;
  out.H.topRightCorner(nx, ma) = task.gamma * T_eff.transpose() * P * Ba;
  out.H.bottomLeftCorner(ma, nx) = out.H.topRightCorner(nx, ma).transpose();
  out.H.bottomRightCorner(ma, ma) = task.R + task.gamma * Ba.transpose() * P * Ba;
  out.K = out.H.bottomRightCorner(ma, ma).ldlt().solve(out.H.bottomLeftCorner(ma, nx));
  return out;
}

bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  // An empty matrix (a failed solve's X and K) has no data pointer: memcmp must not see it.
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 ||
          std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0);
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
}  // namespace

TEST_CASE("the workspace optimum (LqtOptimum, DareSolver, ClosedLoopRadius) is bit for bit the plain one",
          "[agent]") {
  for (const auto& inputs : std::vector<std::vector<std::string>>{{"m1.f", "m2.f", "m3.f"}, {"m3.f", "m2.f"}}) {
    const auto task = three_msd_task(inputs);
    Eigen::MatrixXd Ks;
    REQUIRE(agent::supervisor_lqr(task, Eigen::MatrixXd::Identity(6, 6) * 100,
                                  Eigen::MatrixXd::Identity(3, 3), &Ks)
                .ok());
    // One workspace for a run of identified-looking models: the true plant with seeded random
    // errors in A_d and B_d, and a non-finite one in between (a failed solve, X empty).
    agent::LqtOptimum optimum(task);
    agent::ClosedLoopRadius radius(task);
    Eigen::MatrixXd K_full(task.m, task.n + task.p);
    std::mt19937 rng(17);
    std::normal_distribution<double> noise(0.0, 1e-3);
    int compared = 0;
    for (int trial = 0; trial < 12; ++trial) {
      INFO("inputs " << inputs.size() << " trial " << trial);
      agent::LqtTask model = task;
      model.T.topLeftCorner(task.n, task.n) +=
          Eigen::MatrixXd::NullaryExpr(task.n, task.n, [&] { return noise(rng); });
      model.B1.topRows(task.n) +=
          Eigen::MatrixXd::NullaryExpr(task.n, task.m, [&] { return noise(rng); });
      if (trial == 5) model.B1(0, 0) = std::numeric_limits<double>::quiet_NaN();
      const agent::Optimum fresh = agent::lqt_optimum(model, Ks);
      const agent::Optimum& reused = optimum(model, Ks);
      CHECK(reused.dare.status == fresh.dare.status);
      CHECK(reused.dare.iterations == fresh.dare.iterations);
      CHECK(same_bits(reused.dare.X, fresh.dare.X));
      CHECK(same_bits(reused.H, fresh.H));
      CHECK(same_bits(reused.K, fresh.K));
      if (trial == 5) {
        CHECK(reused.dare.status == linalg::DareStatus::kBadInput);
        CHECK(reused.dare.X.size() == 0);
        CHECK(reused.H.size() == 0);
        continue;
      }
      REQUIRE(reused.ok());
      const PlainOptimum plain = plain_optimum(model, Ks);
      CHECK(same_bits(reused.dare.X, plain.X));
      CHECK(same_bits(reused.dare.K, plain.K_dare));
      CHECK(same_bits(reused.dare.residual, plain.residual));
      CHECK(same_bits(reused.dare.closed_loop_radius, plain.radius));
      CHECK(same_bits(reused.H, plain.H));
      CHECK(same_bits(reused.K, plain.K));
      agent::full_gain(model, reused.K, Ks, K_full);
      radius.set_plant(model);
      const Eigen::MatrixXd A_cl = model.T.topLeftCorner(task.n, task.n) -
                                   model.B1.topRows(task.n) * K_full.leftCols(task.n);
      CHECK(same_bits(radius(K_full), linalg::spectral_radius(A_cl)));
      ++compared;
    }
    CHECK(compared == 11);
  }
}
