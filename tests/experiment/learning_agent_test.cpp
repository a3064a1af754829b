#include "experiment/learning_agent.hpp"

#include <catch2/catch.hpp>

#include "experiment/stages.hpp"

using namespace scl;
using namespace scl::experiment;

TEST_CASE("agent: u = -K y + e on the agent's rows, -k_s y + e on the supervisor's",
          "[experiment]") {
  const StageSpec spec = scl_test::two_mass_supervised_stage();
  Environment env(spec, 1, 0);
  LearningAgent agent(spec, env, nullptr, 1, 0);
  const agent::LqtTask& task = agent.task();
  REQUIRE(task.agent_inputs.size() == 1);
  REQUIRE(task.supervisor_inputs.size() == 1);
  REQUIRE(agent.supervisor_K().rows() == 1);
  CHECK(agent.supervisor_K().norm() > 0.0);  // the LQR row
  CHECK(agent.optimum().ok());
  CHECK(agent.transfer() == nullptr);
  CHECK(agent.initial_H() == Eigen::MatrixXd::Identity(task.n + task.p + 1, task.n + task.p + 1));
  Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(task.n + task.p, -0.3, 0.4);
  Eigen::VectorXd u(task.m);
  agent.act(y, u);
  const Eigen::VectorXd& e = agent.excitation();
  const int ia = task.agent_inputs[0], is = task.supervisor_inputs[0];
  CHECK(u(ia) == Approx((-agent.learner().K() * y)(0) + e(ia)).epsilon(1e-14));
  CHECK(u(is) == Approx(-agent.supervisor_K().row(0).dot(y) + e(is)).epsilon(1e-14));
  CHECK(e.norm() > 0.0);
  // The full gain: the agent's row from the kernel, the supervisor's row as given.
  CHECK(agent.full_gain().row(ia) == agent.learner().K().row(0));
  CHECK(agent.full_gain().row(is) == agent.supervisor_K().row(0));
  const double c = agent.cost(y, u);
  CHECK(c == Approx(y.dot(task.Q1 * y) + u(ia) * task.R(0, 0) * u(ia)).epsilon(1e-14));
}

TEST_CASE("agent: observe hands an epoch to the learner and follows an accepted kernel",
          "[experiment]") {
  const StageSpec spec = scl_test::one_mass_stage();
  Environment env(spec, 2, 0);
  LearningAgent agent(spec, env, nullptr, 2, 0);
  const Eigen::Index nx = agent.task().n + agent.task().p;
  Eigen::VectorXd y(nx), y_next(nx), u(agent.task().m);
  env.reset(y);
  int attempted = 0, accepted = 0;
  for (Eigen::Index k = 0; k < 3 * agent.learner().epoch_length(); ++k) {
    agent.act(y, u);
    env.saturate(u);
    const double c = agent.cost(y, u);
    env.step(u, y_next);
    const agent::UpdateOutcome o = agent.observe(y, c, y_next);
    attempted += o.attempted() ? 1 : 0;
    accepted += o.updated() ? 1 : 0;
    y.swap(y_next);
  }
  CHECK(attempted == 3);
  CHECK(accepted > 0);
  CHECK(agent.full_gain() ==
        agent::full_gain(agent.task(), agent.learner().K(), agent.supervisor_K()));
  CHECK_FALSE(agent.learner().H() == agent.initial_H());
}

TEST_CASE("agent: a carried kernel starts the next stage, by signal name", "[experiment]") {
  const StageSpec spec = scl_test::one_mass_stage();
  Environment env(spec, 1, 0);
  Carry carry;
  LearningAgent first(spec, env, nullptr, 1, 0);
  REQUIRE(static_cast<Eigen::Index>(first.task().Z_names().size()) == first.initial_H().rows());
  carry.kernel_names = first.task().Z_names();
  const auto d = static_cast<Eigen::Index>(carry.kernel_names.size());
  carry.H = Eigen::MatrixXd::Identity(d, d) * 3.0;
  carry.H(0, d - 1) = carry.H(d - 1, 0) = 0.5;
  LearningAgent next(spec, env, &carry, 1, 1);
  REQUIRE(next.transfer() != nullptr);
  CHECK(next.initial_H() == carry.H);
  CHECK(next.transfer()->source_index.size() == static_cast<std::size_t>(d));
  CHECK(next.transfer()->source_index.front() == 0);
  CHECK_FALSE(next.transfer()->note.empty());
  StageSpec no_transfer = spec;
  no_transfer.transfer.enabled = false;
  LearningAgent fresh(no_transfer, env, &carry, 1, 1);
  CHECK(fresh.transfer() == nullptr);
  CHECK(fresh.initial_H() == Eigen::MatrixXd::Identity(d, d));
}

TEST_CASE("agent: inputs held with the previous policy until released (transfer.hold)",
          "[experiment]") {
  const StageSpec first_spec = scl_test::two_mass_supervised_stage();  // agent m3.f, sup. m2.f
  Environment env(first_spec, 1, 0);
  LearningAgent first(first_spec, env, nullptr, 1, 0);
  Carry carry;
  carry.H = first.learner().H();
  carry.kernel_names = first.task().Z_names();
  carry.supervisor_K = first.supervisor_K();
  carry.supervisor_input_names = {"m2.f"};
  carry.X_names = first.task().X_names;
  StageSpec spec = first_spec;
  spec.task.agent_inputs = {"m2.f", "m3.f"};
  spec.supervisor = NoSupervisor{};
  for (const auto& [hold, held] : {std::pair{HoldSpec::kNone, 0}, std::pair{HoldSpec::kNewInputs, 1},
                                    std::pair{HoldSpec::kPolicy, 2}}) {
    spec.transfer.hold = hold;
    LearningAgent next(spec, env, &carry, 1, 1);
    CHECK(next.holding() == (held > 0));
    CHECK(next.held_inputs() == held);
  }
  const int i3_prev = plant::index_of(env.model().input_names, "m3.f");
  {
    // kPolicy: m3.f keeps the previous agent's final gain H_uu⁻¹ H_uX.
    spec.transfer.hold = HoldSpec::kPolicy;
    LearningAgent next(spec, env, &carry, 1, 1);
    CHECK(next.applied_gain().row(i3_prev).isApprox(first.full_gain().row(i3_prev), 1e-12));
    CHECK(next.applied_gain().row(plant::index_of(env.model().input_names, "m2.f")) ==
          first.supervisor_K().row(0));
  }
  spec.transfer.hold = HoldSpec::kNewInputs;
  LearningAgent next(spec, env, &carry, 1, 1);
  const int i2 = plant::index_of(env.model().input_names, "m2.f");
  const int i3 = plant::index_of(env.model().input_names, "m3.f");
  REQUIRE(next.holding());
  // The applied gain flies m2.f with the previous supervisor's row, m3.f with the agent's.
  CHECK(next.applied_gain().row(i2) == first.supervisor_K().row(0));
  CHECK(next.applied_gain().row(i3) == next.full_gain().row(i3));
  CHECK_FALSE(next.full_gain().row(i2) == first.supervisor_K().row(0));  // identity-kernel row
  const Eigen::Index nx = next.task().n + next.task().p;
  Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(nx, -0.3, 0.4), u(next.task().m);
  next.act(y, u);
  const Eigen::VectorXd& e = next.excitation();
  CHECK(u(i2) == Approx(-first.supervisor_K().row(0).dot(y) + e(i2)).epsilon(1e-14));
  CHECK(next.free_proposal()(i2) == Approx(-next.full_gain().row(i2).dot(y) + e(i2)).epsilon(1e-14));
  CHECK(next.free_proposal()(i3) == u(i3));
  next.release();
  CHECK_FALSE(next.holding());
  CHECK(next.applied_gain() == next.full_gain());
  next.act(y, u);
  CHECK(u(i2) == Approx(-next.full_gain().row(i2).dot(y) + next.excitation()(i2)).epsilon(1e-14));
  // held_gain() stays the held policy while released; hold_again() (the filter's last resort
  // flew it, safety.last_resort: held_policy) flies it again.
  CHECK(next.held_gain().row(i2) == first.supervisor_K().row(0));
  next.hold_again();
  REQUIRE(next.holding());
  next.act(y, u);
  CHECK(u(i2) == Approx(-first.supervisor_K().row(0).dot(y) + next.excitation()(i2)).epsilon(1e-14));
  // Without held inputs hold_again() is a no-op and held_gain() is the agent's gain.
  spec.transfer.hold = HoldSpec::kNone;
  LearningAgent free(spec, env, &carry, 1, 1);
  free.hold_again();
  CHECK_FALSE(free.holding());
  CHECK(free.held_gain() == free.full_gain());
}
