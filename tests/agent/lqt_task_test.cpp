#include "agent/lqt_task.hpp"

#include <catch2/catch.hpp>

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
