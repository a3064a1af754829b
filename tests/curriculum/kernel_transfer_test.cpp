#include "curriculum/kernel_transfer.hpp"

#include <catch2/catch.hpp>

#include "agent/lqt_task.hpp"
#include "experiment/stage_runner.hpp"
#include "plant/quadrotor.hpp"

using namespace scl;

namespace {
// The DARE solutions compared here are accurate to ~1e-12 relative; gains derived from them
// through an H_uu solve keep ~1e-9.
constexpr double kGainTol = 1e-8;

Eigen::MatrixXd numbered(Eigen::Index d) {
  Eigen::MatrixXd H(d, d);
  for (Eigen::Index i = 0; i < d; ++i)
    for (Eigen::Index j = 0; j < d; ++j) H(i, j) = 10.0 * static_cast<double>(std::min(i, j)) + static_cast<double>(std::max(i, j)) + 1.0;
  return H;
}

Eigen::MatrixXd gain(const Eigen::MatrixXd& H, Eigen::Index ma) {
  const Eigen::Index nx = H.rows() - ma;
  return H.bottomRightCorner(ma, ma).ldlt().solve(H.bottomLeftCorner(ma, nx));
}
}  // namespace

TEST_CASE("transfer: a mass inserted at the wall (state dimension grows)", "[curriculum]") {
  const std::vector<std::string> old_names = {"m3.x", "m3.v", "ref", "ref.rate", "m3.f"};
  const std::vector<std::string> new_names = {"m2.x", "m3.x", "m2.v", "m3.v", "ref", "ref.rate", "m2.f", "m3.f"};
  const Eigen::MatrixXd H = numbered(5);
  const auto tr = curriculum::transfer_kernel(H, old_names, new_names, true);
  CHECK(tr.copied_entries == 25);
  CHECK(tr.source_index == std::vector<int>{-1, 0, -1, 1, 2, 3, -1, 4});
  CHECK(tr.H(1, 3) == H(0, 1));   // m3.x, m3.v
  CHECK(tr.H(7, 4) == H(4, 2));   // m3.f, ref
  CHECK(tr.H(0, 0) == 1.0);       // new: identity
  CHECK(tr.H(0, 1) == 0.0);
  CHECK(tr.added == std::vector<std::string>{"m2.x", "m2.v", "m2.f"});
  const auto zero = curriculum::transfer_kernel(H, old_names, new_names, false);
  CHECK(zero.H(0, 0) == 0.0);
}

TEST_CASE("transfer: an input handed from the supervisor to the agent, a reference added", "[curriculum]") {
  const std::vector<std::string> old_names = {"psi", "r", "psi_ref", "psi_ref.rate", "tau_z"};
  const std::vector<std::string> new_names = {"psi", "r", "psi_ref", "psi_ref.rate", "phi_ref", "phi_ref.rate", "tau_z", "tau_x"};
  const Eigen::MatrixXd H = numbered(5);
  const auto tr = curriculum::transfer_kernel(H, old_names, new_names, true);
  CHECK(tr.source_index == std::vector<int>{0, 1, 2, 3, -1, -1, 4, -1});
  CHECK(tr.H(6, 0) == H(4, 0));
  CHECK(tr.H(7, 7) == 1.0);
  CHECK(tr.dropped.empty());
}

TEST_CASE("transfer: signals that disappear are dropped", "[curriculum]") {
  const auto tr = curriculum::transfer_kernel(numbered(3), {"a", "b", "u"}, {"a", "u"}, true);
  CHECK(tr.dropped == std::vector<std::string>{"b"});
  CHECK(tr.copied_entries == 4);
  CHECK_THROWS_AS(curriculum::transfer_kernel(numbered(3), {"a", "u"}, {"a"}, true), std::invalid_argument);
}

TEST_CASE("a transferred optimum stays an optimum where the plant part is unchanged", "[curriculum]") {
  // Stage A: 1-MSD tracking one sinusoid. Stage B: the same plant and task plus a second,
  // untracked sinusoid. The optimum of B restricted to A's signals is A's optimum, so the
  // transferred kernel's gain equals K*_B.
  plant::MsdParams msd;
  msd.masses = {{"m3", 0.4, 4, 3}};
  const auto model = plant::discretise(plant::mass_spring_damper(msd), 0.01);
  agent::TaskParams tp;
  tp.errors = {{"m3.x", "ref", 1e5}};
  tp.agent_inputs = {"m3.f"};
  tp.input_weight = {10};
  signal::ReferenceParams ra, rb;
  ra.sinusoids = {{"ref", 0.1, 1.0, 0, 0}};
  rb.sinusoids = {{"ref", 0.1, 1.0, 0, 0}, {"extra", 0.2, 2.0, 0, 0}};
  const auto ta = agent::make_lqt_task(model, signal::Reference(ra, 0.01), tp);
  const auto tb = agent::make_lqt_task(model, signal::Reference(rb, 0.01), tp);
  const auto oa = agent::lqt_optimum(ta, Eigen::MatrixXd::Zero(0, ta.n + ta.p));
  const auto ob = agent::lqt_optimum(tb, Eigen::MatrixXd::Zero(0, tb.n + tb.p));
  REQUIRE(oa.ok());
  REQUIRE(ob.ok());
  const auto tr = curriculum::transfer_kernel(oa.H, ta.Z_names(), tb.Z_names(), true);
  const Eigen::MatrixXd K = gain(tr.H, 1);
  CHECK((K - ob.K).norm() / ob.K.norm() < kGainTol);
}

TEST_CASE("supervisor seeding starts a new agent input with the supervisor's row", "[curriculum]") {
  experiment::Carry prev;
  prev.kernel_names = {"x", "y", "ref", "u1"};
  prev.H = Eigen::MatrixXd::Identity(4, 4) * 2.0;
  prev.H(3, 0) = prev.H(0, 3) = 0.5;
  prev.supervisor_input_names = {"u2"};
  prev.X_names = {"x", "y", "ref"};
  prev.supervisor_K = Eigen::MatrixXd(1, 3);
  prev.supervisor_K << 3.0, -1.0, 0.0;
  experiment::TransferSpec spec;
  spec.new_inputs_from_supervisor = true;
  const std::vector<std::string> names = {"x", "y", "ref", "u1", "u2"};
  const experiment::KernelTransfer tr = experiment::transferred_kernel(spec, prev, names, {"u1", "u2"});
  const Eigen::MatrixXd& H = tr.H;
  const Eigen::MatrixXd K = gain(H, 2);
  CHECK((K.row(1) - prev.supervisor_K.row(0)).norm() < 1e-12);   // u2 starts as the supervisor
  CHECK((K.row(0) - gain(prev.H, 1)).norm() < 1e-12);            // u1 keeps its gain
  CHECK(tr.source_index.back() == -2);
  CHECK(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(H).eigenvalues().minCoeff() > 0.0);
}

TEST_CASE("rotor-speed mapping gives K_Omega = xi^-1 K exactly", "[curriculum]") {
  plant::QuadrotorParams qp;
  experiment::QuadrotorSpec forces{qp, false};
  experiment::PlantSpec plant_spec = forces;
  experiment::Carry prev;
  prev.kernel_names = {"phi", "p", "f_t", "tau_x", "tau_y", "tau_z"};
  Eigen::MatrixXd A = numbered(6);
  prev.H = A * A.transpose() + Eigen::MatrixXd::Identity(6, 6);
  prev.plant = &plant_spec;
  experiment::TransferSpec spec;
  spec.map_rotor_speeds = true;
  const std::vector<std::string> names = {"phi", "p", "Omega1", "Omega2", "Omega3", "Omega4"};
  const Eigen::MatrixXd H =
      experiment::transferred_kernel(spec, prev, names, {"Omega1", "Omega2", "Omega3", "Omega4"}).H;
  const Eigen::MatrixXd K = gain(prev.H, 4);
  const Eigen::MatrixXd K_omega = gain(H, 4);
  const Eigen::MatrixXd expected = plant::rotor_mapping(qp).inverse() * K;
  CHECK((K_omega - expected).norm() / expected.norm() < kGainTol);
}
