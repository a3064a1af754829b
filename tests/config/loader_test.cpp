#include "config/loader.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <string>

#include "common/error.hpp"

namespace {

using scl::config::load_string;
using scl::config::to_yaml;
using scl::experiment::RunSpec;
using scl::experiment::StageSpec;

RunSpec load(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  return load_string(yaml, "cfg/t.yaml", overrides);
}

/// The InputError message of loading `yaml` ("" if it loads).
std::string error_of(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    load(yaml, overrides);
  } catch (const scl::InputError& e) {
    return e.what();
  }
  return "";
}

#define REQUIRE_REJECTS(yaml, expected) \
  CHECK_THAT(error_of(yaml), Catch::Matchers::Contains(expected))

const char* const kMsd = R"(name: msd_test
seed: 7
description: two-stage MSD
defaults:
  dt: 0.01
  duration: 40
  agent: {discount: 0.8}
  task:
    input_weight: 10
  excitation: {type: gaussian, mean: 0, std: 1.5}
  bounds: {lower: -5, upper: 5}
  initial_state:
    - {states: ["*.x"], range: [-0.2, 0.2]}
    - {states: ["*.v"], range: [-0.25, 0.25]}
stages:
  - name: one
    plant:
      type: mass_spring_damper
      masses:
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 0.5, unit: Hz, phase: [0, 6.283185307179586]}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
  - name: two
    duration: 50
    plant:
      type: mass_spring_damper
      masses:
        - {name: m2, m: 0.8, k: 3, c: -1}
        - {name: m3, m: 0.4, k: 4, c: 3}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 3, unit: rad/s, phase: 0.5}
    bounds: {upper: [5, 6]}
    task:
      errors:
        - {state: m3.x, reference: ref, weight: 1e5}
        - {state: m2.x, weight: 1e5}
      input_weight: [10, 20]
)";

const char* const kQuadrotor = R"(stages:
  - plant: {type: quadrotor, mass: 1.5}
    agent: {inputs: [tau_z]}
    reference:
      - {name: psi_ref, amplitude: 0.2, frequency: 0.1, unit: Hz}
    task:
      errors:
        - {state: psi, reference: psi_ref, weight: 100}
        - {state: r, reference: psi_ref.rate}
    supervisor: {type: lqr, Q: 1, R: [1, 2, 3, 4]}
    fatal_bounds:
      - {state: phi, range: [-0.5236, 0.5236]}
  - plant: {type: quadrotor, reduced: false, rotor_inputs: true, b: 3e-3}
    task: {errors: [{state: z}]}
)";

const char* const kLti = R"(name: lti
stages:
  - dt: 0.1
    duration: 5
    episodes: 3
    plant:
      type: lti
      A: [[0, 1], [-2, -3]]
      B: [[0, 0], [1, 0.5]]
      states: [pos, vel]
    agent: {inputs: [u1], algorithm: pi, sample_factor: 3, initial_kernel: zero, learning: false}
    task: {errors: [{state: pos}]}
    excitation: {type: multisine, amplitude: [0.5, 1], f_lo: 0.2, f_hi: 2, tones: 4}
    supervisor: {type: gains, K: [[1, 2]]}
    transfer: {enabled: false, new_entries: zero, new_inputs_from_supervisor: true}
    noise: {mean: 0, std: [0.01, 0.02]}
)";

using V = std::vector<double>;

}  // namespace

TEST_CASE("an MSD curriculum parses, with defaults merged, Hz converted and lists broadcast") {
  const RunSpec s = load(kMsd);
  CHECK(s.name == "msd_test");
  CHECK(s.source == "cfg/t.yaml");
  CHECK(s.seed == 7);
  REQUIRE(s.stages.size() == 2);
  const StageSpec& a = s.stages[0];
  const StageSpec& b = s.stages[1];
  CHECK(a.name == "one");
  CHECK(a.dt == 0.01);
  CHECK(a.duration == 40);
  CHECK(b.duration == 50);
  CHECK(a.steps() == 4000);
  const auto& msd = std::get<scl::plant::MsdParams>(b.plant);
  REQUIRE(msd.masses.size() == 2);
  CHECK(msd.masses[0].name == "m2");
  CHECK(msd.masses[0].m == 0.8);
  CHECK(msd.masses[0].c == -1);
  REQUIRE(a.reference.sinusoids.size() == 1);
  CHECK(a.reference.sinusoids[0].omega == Approx(M_PI));  // 0.5 Hz
  CHECK(a.reference.sinusoids[0].phase_lo == 0);
  CHECK(a.reference.sinusoids[0].phase_hi == Approx(2 * M_PI));
  CHECK(b.reference.sinusoids[0].omega == 3);
  CHECK(b.reference.sinusoids[0].phase_lo == 0.5);
  CHECK(b.reference.sinusoids[0].phase_hi == 0.5);
  // Agent inputs default to every plant input; per-input lists are expanded.
  CHECK(a.task.agent_inputs == std::vector<std::string>{"m3.f"});
  CHECK(b.task.agent_inputs == std::vector<std::string>{"m2.f", "m3.f"});
  CHECK(a.task.input_weight == V{10});
  CHECK(b.task.input_weight == V{10, 20});
  CHECK(a.task.discount == 0.8);
  REQUIRE(b.task.errors.size() == 2);
  CHECK(b.task.errors[0].reference == "ref");
  CHECK(b.task.errors[0].weight == 1e5);
  CHECK(b.task.errors[1].reference.empty());
  const auto& g = std::get<scl::signal::GaussianExcitation>(b.excitation);
  CHECK(g.mean == V{0, 0});
  CHECK(g.std == V{1.5, 1.5});
  // bounds: the stage's upper merges with the inherited lower.
  CHECK(a.bounds.lower == V{-5});
  CHECK(b.bounds.lower == V{-5, -5});
  CHECK(b.bounds.upper == V{5, 6});
  CHECK(b.noise.std == V{0, 0, 0, 0});
  REQUIRE(b.initial_state.size() == 2);
  CHECK(b.initial_state[1].states == std::vector<std::string>{"*.v"});
  CHECK(b.initial_state[1].lower == -0.25);
  CHECK(std::holds_alternative<scl::experiment::NoSupervisor>(b.supervisor));
  CHECK(b.transfer.enabled);
  CHECK(b.initial_kernel == scl::experiment::NewEntries::kIdentity);
  CHECK(s.resolved_yaml == to_yaml(s));
}

TEST_CASE("a quadrotor config parses with Table 4 defaults; the name is the file stem") {
  const RunSpec s = load_string(kQuadrotor, "configs/quad.yaml");
  CHECK(s.name == "quad");
  CHECK(s.seed == 1);
  REQUIRE(s.stages.size() == 2);
  const auto& q = std::get<scl::experiment::QuadrotorSpec>(s.stages[0].plant);
  CHECK(q.params.mass == 1.5);
  CHECK(q.params.Ixx == 0.045667);
  CHECK(q.params.reduced);
  CHECK_FALSE(q.rotor_inputs);
  CHECK(s.stages[0].name == "stage0");
  CHECK(s.stages[1].name == "stage1");
  CHECK(s.stages[0].duration == 50);
  CHECK(s.stages[0].reference.sinusoids[0].omega == Approx(0.2 * M_PI));
  CHECK(s.stages[0].task.errors[1].weight == 1);
  const auto& lqr = std::get<scl::experiment::LqrSupervisor>(s.stages[0].supervisor);
  CHECK(lqr.Q == V(8, 1.0));
  CHECK(lqr.R == V{1, 2, 3, 4});
  REQUIRE(s.stages[0].fatal_bounds.size() == 1);
  CHECK(s.stages[0].fatal_bounds[0].state == "phi");
  CHECK(s.stages[0].fatal_bounds[0].upper == 0.5236);
  const auto& q2 = std::get<scl::experiment::QuadrotorSpec>(s.stages[1].plant);
  CHECK_FALSE(q2.params.reduced);
  CHECK(q2.rotor_inputs);
  CHECK(q2.params.b == 3e-3);
  CHECK(s.stages[1].task.agent_inputs ==
        std::vector<std::string>{"Omega1", "Omega2", "Omega3", "Omega4"});
  CHECK(s.stages[1].noise.mean == V(12, 0.0));
  CHECK(load_string(kQuadrotor, "").name == "config");
}

TEST_CASE("an LTI config parses every section") {
  const RunSpec s = load(kLti);
  const StageSpec& st = s.stages.at(0);
  CHECK(st.episodes == 3);
  CHECK(st.steps() == 50);
  const auto& lti = std::get<scl::plant::LtiParams>(st.plant);
  CHECK(lti.A(1, 0) == -2);
  CHECK(lti.B(1, 1) == 0.5);
  CHECK_FALSE(lti.discrete);
  CHECK(lti.state_names == std::vector<std::string>{"pos", "vel"});
  CHECK(lti.input_names == std::vector<std::string>{"u0", "u1"});
  CHECK(st.task.agent_inputs == std::vector<std::string>{"u1"});
  CHECK(st.learner.algorithm == scl::agent::Algorithm::kPolicyIteration);
  CHECK(st.learner.sample_factor == 3);
  CHECK_FALSE(st.learner.learning);
  CHECK(st.initial_kernel == scl::experiment::NewEntries::kZero);
  const auto& ms = std::get<scl::signal::MultisineExcitation>(st.excitation);
  CHECK(ms.amplitude == V{0.5, 1});
  CHECK(ms.f_hi == 2);
  CHECK(ms.tones == 4);
  const auto& K = std::get<scl::experiment::GainSupervisor>(st.supervisor).K;
  CHECK(K.rows() == 1);
  CHECK(K(0, 1) == 2);
  CHECK_FALSE(st.transfer.enabled);
  CHECK(st.transfer.new_entries == scl::experiment::NewEntries::kZero);
  CHECK(st.transfer.new_inputs_from_supervisor);
  CHECK(st.noise.std == V{0.01, 0.02});
  CHECK(st.bounds.lower.empty());
}

TEST_CASE("--set overrides apply to the raw document before defaults are merged") {
  const RunSpec s =
      load(kMsd, {"seed=3", "defaults.noise.std=0.0012", "stages[0].duration=10",
                  "stages[1].plant.masses[0].k=2", "stages[1].reference[0].phase=[0, 1]",
                  "stages[0].agent.inputs=[m3.f]"});
  CHECK(s.seed == 3);
  CHECK(s.stages[0].duration == 10);
  CHECK(s.stages[1].duration == 50);
  CHECK(s.stages[0].noise.std == V{0.0012, 0.0012});
  CHECK(std::get<scl::plant::MsdParams>(s.stages[1].plant).masses[0].k == 2);
  CHECK(s.stages[1].reference.sinusoids[0].phase_hi == 1);
  CHECK(s.stages[0].task.discount == 0.8);  // the created agent mapping merged with defaults
  CHECK_THAT(error_of(kMsd, {"stages[0].dt=-1"}),
             Catch::Matchers::Contains("--set stages[0].dt: stages[0].dt: expected a number > 0"));
  CHECK_THAT(error_of(kMsd, {"stages[5].dt=1"}),
             Catch::Matchers::Contains("--set stages[5].dt: stages: no item [5], the list has 2"));
  CHECK_THAT(error_of(kMsd, {"seed"}),
             Catch::Matchers::Contains("--set seed: expected yaml.path=value"));
  CHECK_THAT(error_of(kMsd, {"stages[x]=1"}),
             Catch::Matchers::Contains("--set stages[x]: invalid path"));
  CHECK_THAT(error_of(kMsd, {"seed=[1"}), Catch::Matchers::Contains("--set seed: cannot parse"));
  CHECK_THAT(error_of(kMsd, {"seed.x=1"}),
             Catch::Matchers::Contains("--set seed.x: seed: expected a mapping, got \"7\""));
  CHECK_THAT(error_of(kMsd, {"stages[0].typo=1"}),
             Catch::Matchers::Contains("--set stages[0].typo: stages[0].typo: unknown key"));
}

namespace {
void check_same(const RunSpec& a, const RunSpec& b) {
  CHECK(a.name == b.name);
  CHECK(a.seed == b.seed);
  REQUIRE(a.stages.size() == b.stages.size());
  for (std::size_t i = 0; i < a.stages.size(); ++i) {
    const StageSpec& x = a.stages[i];
    const StageSpec& y = b.stages[i];
    CHECK(x.name == y.name);
    CHECK(x.dt == y.dt);
    CHECK(x.duration == y.duration);
    CHECK(x.episodes == y.episodes);
    REQUIRE(x.plant.index() == y.plant.index());
    if (const auto* p = std::get_if<scl::plant::MsdParams>(&x.plant)) {
      const auto& q = std::get<scl::plant::MsdParams>(y.plant);
      REQUIRE(p->masses.size() == q.masses.size());
      for (std::size_t j = 0; j < p->masses.size(); ++j) {
        CHECK(p->masses[j].name == q.masses[j].name);
        CHECK(p->masses[j].m == q.masses[j].m);
        CHECK(p->masses[j].k == q.masses[j].k);
        CHECK(p->masses[j].c == q.masses[j].c);
      }
    } else if (const auto* l = std::get_if<scl::plant::LtiParams>(&x.plant)) {
      const auto& m = std::get<scl::plant::LtiParams>(y.plant);
      CHECK(l->A == m.A);
      CHECK(l->B == m.B);
      CHECK(l->discrete == m.discrete);
      CHECK(l->state_names == m.state_names);
      CHECK(l->input_names == m.input_names);
    } else {
      const auto& u = std::get<scl::experiment::QuadrotorSpec>(x.plant);
      const auto& v = std::get<scl::experiment::QuadrotorSpec>(y.plant);
      CHECK(u.rotor_inputs == v.rotor_inputs);
      CHECK(u.params.reduced == v.params.reduced);
      CHECK(u.params.Ixx == v.params.Ixx);
      CHECK(u.params.Izz == v.params.Izz);
      CHECK(u.params.mass == v.params.mass);
      CHECK(u.params.g == v.params.g);
      CHECK(u.params.arm_angle_deg == v.params.arm_angle_deg);
      CHECK(u.params.b == v.params.b);
      CHECK(u.params.d == v.params.d);
    }
    REQUIRE(x.reference.sinusoids.size() == y.reference.sinusoids.size());
    for (std::size_t j = 0; j < x.reference.sinusoids.size(); ++j) {
      const auto& r = x.reference.sinusoids[j];
      const auto& t = y.reference.sinusoids[j];
      CHECK(r.name == t.name);
      CHECK(r.amplitude == t.amplitude);
      CHECK(r.omega == t.omega);  // written in rad/s with every digit
      CHECK(r.phase_lo == t.phase_lo);
      CHECK(r.phase_hi == t.phase_hi);
    }
    CHECK(x.task.agent_inputs == y.task.agent_inputs);
    CHECK(x.task.input_weight == y.task.input_weight);
    CHECK(x.task.discount == y.task.discount);
    REQUIRE(x.task.errors.size() == y.task.errors.size());
    for (std::size_t j = 0; j < x.task.errors.size(); ++j) {
      CHECK(x.task.errors[j].state == y.task.errors[j].state);
      CHECK(x.task.errors[j].reference == y.task.errors[j].reference);
      CHECK(x.task.errors[j].weight == y.task.errors[j].weight);
    }
    CHECK(x.learner.algorithm == y.learner.algorithm);
    CHECK(x.learner.sample_factor == y.learner.sample_factor);
    CHECK(x.learner.max_condition == y.learner.max_condition);
    CHECK(x.learner.learning == y.learner.learning);
    CHECK(x.divergence_limit == y.divergence_limit);
    REQUIRE(x.initial_policy.index() == y.initial_policy.index());
    if (const auto* g = std::get_if<scl::experiment::InitialGain>(&x.initial_policy)) {
      const auto& h = std::get<scl::experiment::InitialGain>(y.initial_policy);
      CHECK(g->inputs == h.inputs);
      CHECK(g->states == h.states);
      CHECK(g->K == h.K);
    } else if (const auto* k = std::get_if<scl::experiment::InitialKernel>(&x.initial_policy)) {
      const auto& l = std::get<scl::experiment::InitialKernel>(y.initial_policy);
      CHECK(k->signals == l.signals);
      CHECK(k->H == l.H);
    } else if (const auto* p = std::get_if<scl::experiment::PriorModelPolicy>(&x.initial_policy)) {
      const auto& q = std::get<scl::experiment::PriorModelPolicy>(y.initial_policy);
      CHECK(p->A == q.A);
      CHECK(p->B == q.B);
      CHECK(p->discrete == q.discrete);
    }
    REQUIRE(x.excitation.index() == y.excitation.index());
    if (const auto* g = std::get_if<scl::signal::GaussianExcitation>(&x.excitation)) {
      CHECK(g->mean == std::get<scl::signal::GaussianExcitation>(y.excitation).mean);
      CHECK(g->std == std::get<scl::signal::GaussianExcitation>(y.excitation).std);
    } else if (const auto* m = std::get_if<scl::signal::MultisineExcitation>(&x.excitation)) {
      const auto& n = std::get<scl::signal::MultisineExcitation>(y.excitation);
      CHECK(m->amplitude == n.amplitude);
      CHECK(m->f_lo == n.f_lo);
      CHECK(m->f_hi == n.f_hi);
      CHECK(m->tones == n.tones);
    }
    CHECK(x.noise.mean == y.noise.mean);
    CHECK(x.noise.std == y.noise.std);
    CHECK(x.bounds.lower == y.bounds.lower);
    CHECK(x.bounds.upper == y.bounds.upper);
    REQUIRE(x.initial_state.size() == y.initial_state.size());
    for (std::size_t j = 0; j < x.initial_state.size(); ++j) {
      CHECK(x.initial_state[j].states == y.initial_state[j].states);
      CHECK(x.initial_state[j].lower == y.initial_state[j].lower);
      CHECK(x.initial_state[j].upper == y.initial_state[j].upper);
    }
    REQUIRE(x.supervisor.index() == y.supervisor.index());
    if (const auto* l = std::get_if<scl::experiment::LqrSupervisor>(&x.supervisor)) {
      CHECK(l->Q == std::get<scl::experiment::LqrSupervisor>(y.supervisor).Q);
      CHECK(l->R == std::get<scl::experiment::LqrSupervisor>(y.supervisor).R);
    } else if (const auto* k = std::get_if<scl::experiment::GainSupervisor>(&x.supervisor)) {
      const auto& K2 = std::get<scl::experiment::GainSupervisor>(y.supervisor).K;
      CHECK(k->K.rows() == K2.rows());
      CHECK(k->K.cols() == K2.cols());
      CHECK(k->K == K2);
    }
    REQUIRE(x.fatal_bounds.size() == y.fatal_bounds.size());
    for (std::size_t j = 0; j < x.fatal_bounds.size(); ++j) {
      CHECK(x.fatal_bounds[j].state == y.fatal_bounds[j].state);
      CHECK(x.fatal_bounds[j].lower == y.fatal_bounds[j].lower);
      CHECK(x.fatal_bounds[j].upper == y.fatal_bounds[j].upper);
    }
    CHECK(x.transfer.enabled == y.transfer.enabled);
    CHECK(x.transfer.new_entries == y.transfer.new_entries);
    CHECK(x.transfer.new_inputs_from_supervisor == y.transfer.new_inputs_from_supervisor);
    CHECK(x.initial_kernel == y.initial_kernel);
  }
}
}  // namespace

TEST_CASE("divergence_limit and agent.initial_policy parse, with their defaults") {
  using scl::experiment::InitialGain;
  using scl::experiment::InitialKernel;
  using scl::experiment::PriorModelPolicy;
  const RunSpec plain = load(kLti);
  CHECK(plain.stages[0].divergence_limit == 1e6);
  CHECK(std::holds_alternative<scl::experiment::NoInitialPolicy>(plain.stages[0].initial_policy));
  const std::string lti = R"(stages:
  - plant: {type: lti, A: [[0, 1], [2, -1]], B: [[0], [1]], states: [pos, vel], inputs: [f]}
    reference: [{name: ref, amplitude: 0.1, frequency: 1, unit: rad/s}]
    task: {errors: [{state: pos, reference: ref}]}
    divergence_limit: 250
)";
  const RunSpec gain = load(lti + "    agent: {initial_policy: {type: gain, states: [vel, pos], K: [[1, 4]]}}\n");
  CHECK(gain.stages[0].divergence_limit == 250);
  const auto& g = std::get<InitialGain>(gain.stages[0].initial_policy);
  CHECK(g.inputs == std::vector<std::string>{"f"});  // default: the agent inputs
  CHECK(g.states == std::vector<std::string>{"vel", "pos"});
  CHECK(g.K(0, 1) == 4);
  const RunSpec all_spec = load(lti + "    agent: {initial_policy: {type: gain, K: [[1, 2, 3, 4]]}}\n");
  const auto& all = std::get<InitialGain>(all_spec.stages[0].initial_policy);
  CHECK(all.states == std::vector<std::string>{"pos", "vel", "ref", "ref.rate"});  // default: x, r
  const RunSpec k_spec =
      load(lti + "    agent: {initial_policy: {type: kernel, signals: [f, pos], H: [[2, 1], [1, 3]]}}\n");
  const auto& k = std::get<InitialKernel>(k_spec.stages[0].initial_policy);
  CHECK(k.signals == std::vector<std::string>{"f", "pos"});
  CHECK(k.H(0, 1) == 1);
  const RunSpec pm_spec =
      load(lti + "    agent: {initial_policy: {type: prior_model, A: [[0, 1], [1, -1]], B: [[0], [2]]}}\n");
  const auto& pm = std::get<PriorModelPolicy>(pm_spec.stages[0].initial_policy);
  CHECK(pm.B(1, 0) == 2);
  CHECK_FALSE(pm.discrete);
  // Each round-trips through the resolved config.
  for (const std::string policy :
       {"{type: gain, states: [vel, pos], K: [[1, 4]]}", "{type: kernel, signals: [f, pos], H: [[2, 1], [1, 3]]}",
        "{type: prior_model, A: [[0, 1], [1, -1]], B: [[0], [2]], discrete: false}", "{type: none}"}) {
    const RunSpec s = load(lti + "    agent: {initial_policy: " + policy + "}\n");
    INFO(s.resolved_yaml);
    const RunSpec back = load_string(s.resolved_yaml, "resolved.yaml");
    check_same(s, back);
    CHECK(back.resolved_yaml == s.resolved_yaml);
  }
  // A stage's own type replaces the one inherited from defaults.
  const RunSpec inherited = load("defaults:\n  agent: {initial_policy: {type: gain, K: [[1, 2, 0, 0]]}}\n" +
                                 lti + "  - plant: {type: lti, A: [[1]], B: [[1]]}\n"
                                       "    task: {errors: [{state: x0}]}\n"
                                       "    agent: {initial_policy: {type: none}}\n");
  CHECK(std::holds_alternative<InitialGain>(inherited.stages[0].initial_policy));
  CHECK(std::holds_alternative<scl::experiment::NoInitialPolicy>(inherited.stages[1].initial_policy));
}

TEST_CASE("rule: divergence_limit and initial_policy") {
  const std::string lti = R"(stages:
  - plant: {type: lti, A: [[0, 1], [2, -1]], B: [[0], [1]], states: [pos, vel], inputs: [f]}
    task: {errors: [{state: pos}]}
)";
  REQUIRE_REJECTS(lti + "    divergence_limit: -1\n", "stages[0].divergence_limit: expected a number > 0, got -1");
  REQUIRE_REJECTS(lti + "    divergence_limit: .nan\n", "stages[0].divergence_limit: expected a finite number");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: gain, K: [[1]]}}\n",
                  "stages[0].agent.initial_policy.K: expected a 1x2 matrix, u_a = -K [x; r]: one row per "
                  "agent input (f), one column per state (pos, vel)");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: gain, inputs: [pos], K: [[1, 2]]}}\n",
                  "stages[0].agent.initial_policy.inputs[0]: expected agent inputs (one of f), got \"pos\"");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: gain}}\n", "stages[0].agent.initial_policy.K: required key");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: gain, K: [[1, 2]], H: [[1]]}}\n",
                  "stages[0].agent.initial_policy.H: unknown key (allowed: type, K, inputs, states)");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: kernel, H: [[1, 0], [0, 1]]}}\n",
                  "stages[0].agent.initial_policy.H: expected a 3x3 symmetric matrix, q = Z'HZ, one row and "
                  "column per signal (pos, vel, f)");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: prior_model, A: [[0, 1], [2, -1]], B: [[0], [1], [0]]}}\n",
                  "stages[0].agent.initial_policy.B: expected a 2x1 matrix, one row per plant state (pos, vel), "
                  "one column per plant input (f), got 3x1");
  REQUIRE_REJECTS(lti + "    agent: {initial_policy: {type: prior_model, B: [[0], [1]]}}\n",
                  "stages[0].agent.initial_policy.A: required key is missing");
}

TEST_CASE("the resolved config loads back to the same spec") {
  const char* const kGainsAllAgent = R"(stages:
  - plant: {type: lti, A: [[1]], B: [[1]], discrete: true, states: ["weird name: *"]}
    task: {errors: [{state: "weird name: *"}]}
    supervisor: {type: gains, K: []}
    excitation: {type: none}
)";
  for (const char* yaml : {kMsd, kQuadrotor, kLti, kGainsAllAgent}) {
    const RunSpec s = load(yaml);
    const std::string text = to_yaml(s);
    INFO(text);
    const RunSpec back = load_string(text, "resolved.yaml");
    check_same(s, back);
    CHECK(back.resolved_yaml == s.resolved_yaml);
    CHECK(to_yaml(back) == text);
  }
}

TEST_CASE("the set representation and closeness search options load, and round-trip") {
  const RunSpec s = scl::config::load_file(
      std::string(SCL_SOURCE_DIR) + "/configs/msd/safe_curriculum.yaml",
      {"defaults.safety.sets=zonotope", "defaults.safety.zonotope_order=3",
       "defaults.safety.closeness_search=neighbours"});
  for (const auto& st : s.stages) {
    const auto* sh = std::get_if<scl::experiment::SherpaSpec>(&st.safety);
    REQUIRE(sh != nullptr);
    CHECK(sh->sets == scl::experiment::SetsSpec::kZonotope);
    CHECK(sh->zonotope_order == 3);
    CHECK(sh->closeness_search == scl::experiment::ClosenessSearchSpec::kNeighbours);
  }
  const std::string text = to_yaml(s);
  CHECK(text.find("sets: zonotope") != std::string::npos);
  CHECK(text.find("closeness_search: neighbours") != std::string::npos);
  const RunSpec back = load_string(text, "resolved.yaml");
  CHECK(to_yaml(back) == text);
  // The defaults, on a config that names neither (msd/safe_curriculum names neighbours).
  const RunSpec plain = scl::config::load_file(
      std::string(SCL_SOURCE_DIR) + "/configs/quadrotor/safe_curriculum.yaml", {});
  int filtered = 0;
  for (const auto& st : plain.stages) {
    const auto* sh = std::get_if<scl::experiment::SherpaSpec>(&st.safety);
    if (sh == nullptr) continue;
    ++filtered;
    CHECK(sh->sets == scl::experiment::SetsSpec::kInterval);
    CHECK(sh->closeness_search == scl::experiment::ClosenessSearchSpec::kCell);
  }
  CHECK(filtered > 0);
}

TEST_CASE("sysid.estimator loads, round-trips, and rejects a bad value or a non-growing window") {
  const std::string path = std::string(SCL_SOURCE_DIR) + "/configs/msd/safe_curriculum.yaml";
  const RunSpec iv = scl::config::load_file(path, {"defaults.sysid.estimator=instrumental"});
  for (const auto& st : iv.stages)
    CHECK(st.sysid.options.estimator == scl::sysid::Estimator::kInstrumental);
  const std::string text = to_yaml(iv);
  CHECK(text.find("estimator: instrumental") != std::string::npos);
  const RunSpec back = load_string(text, "resolved.yaml");
  CHECK(to_yaml(back) == text);
  const RunSpec ls = scl::config::load_file(path, {"defaults.sysid.estimator=least_squares"});
  for (const auto& st : ls.stages)
    CHECK(st.sysid.options.estimator == scl::sysid::Estimator::kLeastSquares);
  // The default is not written: least-squares configs resolve as before the option existed.
  const std::string ls_text = to_yaml(ls);
  const std::size_t sysid_at = ls_text.find("sysid: {");
  REQUIRE(sysid_at != std::string::npos);
  CHECK(ls_text.substr(sysid_at, ls_text.find('\n', sysid_at) - sysid_at).find("estimator") ==
        std::string::npos);
  CHECK_THROWS_WITH(scl::config::load_file(path, {"defaults.sysid.estimator=ols"}),
                    Catch::Matchers::Contains(
                        "sysid.estimator: expected least_squares or instrumental, got \"ols\""));
  CHECK_THROWS_WITH(
      scl::config::load_file(path, {"defaults.sysid.estimator=instrumental",
                                    "defaults.sysid.window=forgetting"}),
      Catch::Matchers::Contains("the instrumental estimator supports the growing window only"));
}

TEST_CASE("file errors: missing file, syntax errors, duplicate keys, several documents") {
  CHECK_THROWS_WITH(scl::config::load_file("/nonexistent/x.yaml"),
                    Catch::Matchers::StartsWith("/nonexistent/x.yaml: cannot open config file: "));
  CHECK_THROWS_AS(scl::config::load_file(SCL_SOURCE_DIR "/tests"), scl::InputError);
  REQUIRE_REJECTS("stages:\n  - dt: [1, 2\n", "cfg/t.yaml:3:1: YAML syntax error");
  REQUIRE_REJECTS("seed: 1\nseed: 2\n", "cfg/t.yaml:2:1: seed: duplicate key");
  REQUIRE_REJECTS("seed: 1\n---\nseed: 2\n", "expected one YAML document, got 2");
  REQUIRE_REJECTS("", "cfg/t.yaml:1:1: (top level): expected a mapping, got null");
}

// One stage on which each rule below changes or adds one line. Lines of kBase:
// 1 stages, 2 dt, 3 duration, 4 plant, 5 type, 6 masses, 7 m1, 8 m2, 9 reference, 10 ref,
// 11 task, 12 errors, 13 m2.x; appended lines start at 14.
namespace {
const std::string kBase = R"(stages:
  - dt: 0.01
    duration: 1
    plant:
      type: mass_spring_damper
      masses:
        - {name: m1, m: 1, k: 1, c: 1}
        - {name: m2, m: 1, k: 1, c: 1}
    reference:
      - {name: ref, amplitude: 0.1, frequency: 1, unit: rad/s}
    task:
      errors:
        - {state: m2.x, reference: ref, weight: 1}
)";
/// kBase with line `line` (1-based) replaced by `text`.
std::string with_line(int line, const std::string& text) {
  std::string out;
  std::size_t pos = 0;
  for (int i = 1; pos < kBase.size(); ++i) {
    const std::size_t end = kBase.find('\n', pos);
    out += (i == line ? text : kBase.substr(pos, end - pos)) + "\n";
    pos = end + 1;
  }
  return out;
}
std::string with(const std::string& extra) { return kBase + extra; }
}  // namespace

TEST_CASE("the base config of the rule tests is valid") { CHECK(error_of(kBase).empty()); }

TEST_CASE("rule: unknown keys are rejected at every level, listing the allowed keys") {
  REQUIRE_REJECTS("stage: []\n", "cfg/t.yaml:1:1: stage: unknown key (allowed: name, description");
  REQUIRE_REJECTS(with("    dtt: 1\n"), "cfg/t.yaml:14:5: stages[0].dtt: unknown key");
  REQUIRE_REJECTS(
      with_line(7, "        - {name: m1, m: 1, k: 1, c: 1, x: 0}"),
      "cfg/t.yaml:7:40: stages[0].plant.masses[0].x: unknown key (allowed: name, m, k, c)");
  REQUIRE_REJECTS(with("    excitation: {type: none, std: 1}\n"),
                  "cfg/t.yaml:14:30: stages[0].excitation.std: unknown key (allowed: type)");
}

TEST_CASE("rule: wrong types name what was expected and what was found") {
  REQUIRE_REJECTS(with_line(2, "  - dt: [1]"),
                  "cfg/t.yaml:2:9: stages[0].dt: expected a number, got a sequence");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 1, k: abc, c: 1}"),
                  "cfg/t.yaml:7:31: stages[0].plant.masses[0].k: expected a number, got \"abc\"");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 1, k: \"1\", c: 1}"),
                  "stages[0].plant.masses[0].k: expected a number, got \"1\"");
  REQUIRE_REJECTS(
      with("    agent: {learning: yes}\n"),
      "cfg/t.yaml:14:23: stages[0].agent.learning: expected true or false, got \"yes\"");
  REQUIRE_REJECTS(with("    agent: {inputs: m1.f}\n"),
                  "stages[0].agent.inputs: expected a list, got \"m1.f\"");
  REQUIRE_REJECTS("seed: -1\nstages: []\n",
                  "cfg/t.yaml:1:7: seed: expected an integer >= 0, got -1");
  REQUIRE_REJECTS(with("    episodes: 1.5\n"),
                  "cfg/t.yaml:14:15: stages[0].episodes: expected an integer, got 1.5");
  REQUIRE_REJECTS("stages: {}\n",
                  "cfg/t.yaml:1:9: stages: expected a non-empty list, got a mapping");
  REQUIRE_REJECTS("defaults: 3\nstages: []\n", "defaults: expected a mapping of stage keys");
  REQUIRE_REJECTS("stages: [3]\n", "cfg/t.yaml:1:10: stages[0]: expected a mapping, got \"3\"");
}

TEST_CASE("rule: non-finite numbers are rejected everywhere") {
  REQUIRE_REJECTS(
      with_line(10, "      - {name: ref, amplitude: .nan, frequency: 1, unit: rad/s}"),
      "cfg/t.yaml:10:32: stages[0].reference[0].amplitude: expected a finite number, got .nan");
  REQUIRE_REJECTS(with_line(3, "    duration: .inf"),
                  "cfg/t.yaml:3:15: stages[0].duration: expected a finite number, got .inf");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 1, k: -.Inf, c: 1}"),
                  "stages[0].plant.masses[0].k: expected a finite number");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 1e999, k: 1, c: 1}"),
                  "stages[0].plant.masses[0].m: expected a finite number, got 1e999");
}

TEST_CASE("rule: required keys, reported at the parent mapping") {
  REQUIRE_REJECTS("seed: 1\n", "cfg/t.yaml:1:1: stages: required key is missing");
  REQUIRE_REJECTS(with_line(11, "    tusk:"), "cfg/t.yaml:11:5: stages[0].tusk: unknown key");
  REQUIRE_REJECTS("stages:\n  - task: {errors: [{state: a}]}\n",
                  "cfg/t.yaml:2:5: stages[0].plant: required key is missing");
  REQUIRE_REJECTS(kBase.substr(0, kBase.find("    task:")),
                  "cfg/t.yaml:2:5: stages[0].task: required key is missing");
  REQUIRE_REJECTS("stages:\n  - plant: {type: quadrotor}\n    task: {input_weight: 1}\n",
                  "cfg/t.yaml:3:11: stages[0].task.errors: required key is missing");
  REQUIRE_REJECTS(with_line(5, "      tipe: mass_spring_damper"),
                  "cfg/t.yaml:5:7: stages[0].plant.type: required key is missing (expected one of "
                  "mass_spring_damper, lti, quadrotor)");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 1, c: 1}"),
                  "cfg/t.yaml:7:11: stages[0].plant.masses[0].k: required key is missing");
}

TEST_CASE("rule: stage list, dt, duration, episodes") {
  REQUIRE_REJECTS("stages: []\n", "cfg/t.yaml:1:9: stages: expected a non-empty list, got []");
  REQUIRE_REJECTS(with_line(2, "  - dt: 0"),
                  "cfg/t.yaml:2:9: stages[0].dt: expected a number > 0, got 0");
  REQUIRE_REJECTS(with_line(3, "    duration: -1"),
                  "cfg/t.yaml:3:15: stages[0].duration: expected a number > 0, got -1");
  REQUIRE_REJECTS(with_line(3, "    duration: 0.001"),
                  "cfg/t.yaml:3:15: stages[0].duration: expected at least one step");
  REQUIRE_REJECTS(
      with("    episodes: 0\n"),
      "cfg/t.yaml:14:15: stages[0].episodes: expected an integer in [1, 1000000000], got 0");
}

TEST_CASE("rule: size limits on steps, recorded numbers and the kernel dimension") {
  REQUIRE_REJECTS(
      with_line(3, "    duration: 1e9"),
      "cfg/t.yaml:3:15: stages[0].duration: episodes x duration / dt = 1e+11 steps, more "
      "than the limit of 1e8");
  REQUIRE_REJECTS(with("    episodes: 1000001\n"), "stages[0].duration: episodes x duration / dt");
  // 3 stages of 1e8 steps of a 2-mass system with one sinusoid: 3e8 x (8 + 2 + 4 + 2) numbers.
  const std::string three = R"(defaults:
  duration: 1e6
  plant:
    type: mass_spring_damper
    masses: [{name: m1, m: 1, k: 1, c: 1}, {name: m2, m: 1, k: 1, c: 1}]
  reference: [{name: ref, amplitude: 0.1, frequency: 1, unit: rad/s}]
  task: {errors: [{state: m2.x, reference: ref}]}
stages: [{}, {}, {}]
)";
  REQUIRE_REJECTS(three, "cfg/t.yaml:8:9: stages: the run records 4.8e+09 numbers");
  std::string masses;
  for (int i = 0; i < 22; ++i)
    masses += "        - {name: a" + std::to_string(i) + ", m: 1, k: 1, c: 1}\n";
  REQUIRE_REJECTS("stages:\n  - plant:\n      type: mass_spring_damper\n      masses:\n" + masses +
                      "    task: {errors: [{state: a0.x}]}\n",
                  "cfg/t.yaml:2:5: stages[0]: kernel dimension d = n + p + m_a = 44 + 0 + 22 = 66, "
                  "more than the limit of 64");
}

TEST_CASE("rule: mass-spring-damper masses") {
  REQUIRE_REJECTS("stages:\n  - plant: {type: mass_spring_damper, masses: []}\n",
                  "cfg/t.yaml:2:47: stages[0].plant.masses: expected a non-empty list, got []");
  REQUIRE_REJECTS(with_line(7, "        - {name: m1, m: 0, k: 1, c: 1}"),
                  "cfg/t.yaml:7:25: stages[0].plant.masses[0].m: expected a number > 0, got 0");
  REQUIRE_REJECTS(with_line(7, "        - {name: m2, m: 1, k: 1, c: 1}"),
                  "cfg/t.yaml:8:18: stages[0].plant.masses[1].name: duplicate mass name \"m2\"");
}

namespace {
std::string lti(const std::string& plant, const std::string& task = "{errors: [{state: x0}]}") {
  return "stages:\n  - plant: {type: lti, " + plant + "}\n    task: " + task + "\n";
}
}  // namespace

TEST_CASE("rule: lti matrices and names") {
  REQUIRE_REJECTS(
      lti("A: [[1, 2, 3], [4, 5, 6]], B: [[1], [1]]"),
      "cfg/t.yaml:2:27: stages[0].plant.A: expected a square non-empty matrix, got 2x3");
  REQUIRE_REJECTS(lti("A: [], B: [[1]]"),
                  "stages[0].plant.A: expected a square non-empty matrix, got 0x0");
  REQUIRE_REJECTS(
      lti("A: [[1, 2], [3]], B: [[1], [1]]"),
      "cfg/t.yaml:2:36: stages[0].plant.A[1]: expected 2 numbers (as many as in row 0), got 1");
  REQUIRE_REJECTS(lti("A: [1, 2], B: [[1]]"),
                  "stages[0].plant.A[0]: expected a matrix row (a list of numbers), got \"1\"");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[1], [2]]"),
                  "cfg/t.yaml:2:37: stages[0].plant.B: expected 1 rows (one per row of A), got 2");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[]]"), "stages[0].plant.B: expected at least one column");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[1]], states: [a, b]"),
                  "stages[0].plant.states: expected 1 names (one per row of A), got 2");
  REQUIRE_REJECTS(lti("A: [[1, 0], [0, 1]], B: [[1], [1]], states: [a, a]"),
                  "cfg/t.yaml:2:72: stages[0].plant.states[1]: duplicate name \"a\"");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[1]], states: [a], inputs: [a]", "{errors: [{state: a}]}"),
                  "stages[0].plant.inputs[0]: name \"a\" is both a state and an input name");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[1]], states: [u0]", "{errors: [{state: u0}]}"),
                  "stages[0].plant.states[0]: name \"u0\" is both a state and an input name");
  REQUIRE_REJECTS(lti("A: [[1]], B: [[1]], discrete: 1"),
                  "stages[0].plant.discrete: expected true or false, got \"1\"");
}

TEST_CASE("rule: quadrotor parameters") {
  REQUIRE_REJECTS(
      "stages:\n  - plant: {type: quadrotor, Ixx: 0}\n    task: {errors: [{state: phi}]}\n",
      "cfg/t.yaml:2:35: stages[0].plant.Ixx: expected a number > 0, got 0");
  REQUIRE_REJECTS("stages:\n  - plant: {type: quadrotr}\n",
                  "stages[0].plant.type: expected one of mass_spring_damper, lti, quadrotor, got "
                  "\"quadrotr\"");
}

TEST_CASE("rule: reference unit, phase and names") {
  REQUIRE_REJECTS(with_line(10, "      - {name: ref, amplitude: 0.1, frequency: 1}"),
                  "cfg/t.yaml:10:9: stages[0].reference[0].unit: required key is missing");
  REQUIRE_REJECTS(
      with_line(10, "      - {name: ref, amplitude: 0.1, frequency: 1, unit: deg}"),
      "cfg/t.yaml:10:57: stages[0].reference[0].unit: expected one of rad/s, Hz, got \"deg\"");
  REQUIRE_REJECTS(
      with_line(10, "      - {name: ref, amplitude: 0.1, frequency: 1, unit: Hz, phase: [1, 0]}"),
      "cfg/t.yaml:10:68: stages[0].reference[0].phase: expected lo <= hi, got [1, 0]");
  REQUIRE_REJECTS(
      with_line(10, "      - {name: ref, amplitude: 0.1, frequency: 1, unit: Hz, phase: [1]}"),
      "stages[0].reference[0].phase: expected a range [lo, hi], got a list of 1");
  REQUIRE_REJECTS(with_line(10, "      - {name: ref, amplitude: 0.1, frequency: -1, unit: Hz}"),
                  "stages[0].reference[0].frequency: expected a number >= 0, got -1");
  REQUIRE_REJECTS(
      with_line(10,
                "      - {name: ref, amplitude: 0.1, frequency: 1, unit: Hz}\n"
                "      - {name: ref, amplitude: 1, frequency: 2, unit: Hz}"),
      "cfg/t.yaml:11:16: stages[0].reference[1].name: reference state \"ref\" is defined "
      "twice");
  REQUIRE_REJECTS(
      with_line(10, "      - {name: m1.x, amplitude: 0.1, frequency: 1, unit: Hz}"),
      "stages[0].reference[0].name: reference state \"m1.x\" has the name of a plant signal");
}

TEST_CASE("rule: per-item lists have one value or one per item") {
  REQUIRE_REJECTS(
      with("    bounds: {lower: [1, 2, 3], upper: 5}\n"),
      "cfg/t.yaml:14:21: stages[0].bounds.lower: expected 1 or 2 numbers (one per plant "
      "input), got 3");
  REQUIRE_REJECTS(with("    noise: {std: [0, 0, 0]}\n"),
                  "stages[0].noise.std: expected 1 or 4 numbers (one per plant state), got 3");
  REQUIRE_REJECTS(
      with_line(11, "    task:\n      input_weight: [1, 2, 3]"),
      "stages[0].task.input_weight: expected 1 or 2 numbers (one per agent input), got 3");
  REQUIRE_REJECTS(with("    bounds: {lower: [], upper: 5}\n"),
                  "stages[0].bounds.lower: expected 1 or 2 numbers (one per plant input), got 0");
}

TEST_CASE("rule: agent inputs, algorithm, discount, sample factor, initial kernel") {
  REQUIRE_REJECTS(
      with("    agent: {inputs: [m1.f, m9.f]}\n"),
      "cfg/t.yaml:14:28: stages[0].agent.inputs[1]: expected a plant input (one of m1.f, "
      "m2.f), got \"m9.f\"");
  REQUIRE_REJECTS(with("    agent: {inputs: [m1.f, m1.f]}\n"),
                  "cfg/t.yaml:14:28: stages[0].agent.inputs[1]: duplicate name \"m1.f\"");
  REQUIRE_REJECTS(with("    agent: {inputs: []}\n"),
                  "stages[0].agent.inputs: expected a non-empty list");
  REQUIRE_REJECTS(
      with("    agent: {algorithm: sarsa}\n"),
      "cfg/t.yaml:14:24: stages[0].agent.algorithm: expected one of vi, pi, model_based, got \"sarsa\"");
  REQUIRE_REJECTS(with("    agent: {discount: 0}\n"),
                  "cfg/t.yaml:14:23: stages[0].agent.discount: expected a number in (0, 1], got 0");
  REQUIRE_REJECTS(with("    agent: {discount: 1.01}\n"),
                  "stages[0].agent.discount: expected a number in (0, 1]");
  REQUIRE_REJECTS(with("    agent: {sample_factor: 0.5}\n"),
                  "stages[0].agent.sample_factor: expected a number >= 1, got 0.5");
  REQUIRE_REJECTS(with("    agent: {initial_kernel: random}\n"),
                  "stages[0].agent.initial_kernel: expected one of identity, zero");
  CHECK(load(with("    agent: {discount: 1}\n")).stages[0].task.discount == 1);
}

TEST_CASE("rule: task errors refer to plant states and reference states") {
  REQUIRE_REJECTS(
      with_line(13, "        - {state: m3.x, reference: ref, weight: 1}"),
      "cfg/t.yaml:13:19: stages[0].task.errors[0].state: expected a plant state (one of "
      "m1.x, m2.x, m1.v, m2.v), got \"m3.x\"");
  REQUIRE_REJECTS(
      with_line(13, "        - {state: m2.x, reference: rf, weight: 1}"),
      "cfg/t.yaml:13:36: stages[0].task.errors[0].reference: expected a reference state "
      "(one of ref, ref.rate), got \"rf\"");
  REQUIRE_REJECTS(with_line(13, "        - {state: m2.x, reference: ref, weight: -1}"),
                  "stages[0].task.errors[0].weight: expected a number >= 0, got -1");
  REQUIRE_REJECTS("stages:\n  - plant: {type: quadrotor}\n    task: {errors: []}\n",
                  "cfg/t.yaml:3:20: stages[0].task.errors: expected a non-empty list, got []");
  REQUIRE_REJECTS(with_line(11, "    task:\n      input_weight: 0"),
                  "stages[0].task.input_weight: expected a number > 0, got 0");
  CHECK(load(with_line(13, "        - {state: m2.v, reference: ref.rate}"))
            .stages[0]
            .task.errors[0]
            .weight == 1);
}

TEST_CASE("rule: excitation types and their keys") {
  REQUIRE_REJECTS(
      with("    excitation: {type: white}\n"),
      "stages[0].excitation.type: expected one of none, gaussian, multisine, got \"white\"");
  REQUIRE_REJECTS(with("    excitation: {std: -1}\n"),
                  "cfg/t.yaml:14:23: stages[0].excitation.std: expected a number >= 0, got -1");
  REQUIRE_REJECTS(with("    excitation: {type: gaussian, tones: 3}\n"),
                  "stages[0].excitation.tones: unknown key (allowed: type, mean, std)");
  REQUIRE_REJECTS(with("    excitation: {type: multisine, f_lo: 0}\n"),
                  "stages[0].excitation.f_lo: expected a number > 0, got 0");
  REQUIRE_REJECTS(
      with("    excitation: {type: multisine, f_lo: 2, f_hi: 1}\n"),
      "cfg/t.yaml:14:50: stages[0].excitation.f_hi: expected a number >= f_lo (2), got 1");
  REQUIRE_REJECTS(
      with("    excitation: {type: multisine, f_lo: 2}\n"),
      "cfg/t.yaml:14:17: stages[0].excitation.f_hi: expected a number >= f_lo (2), got 1");
  REQUIRE_REJECTS(
      with("    excitation: {type: multisine, f_hi: 50}\n"),
      "stages[0].excitation.f_hi: expected a number below the Nyquist frequency 1/(2 dt) = "
      "50 Hz, got 50");
  REQUIRE_REJECTS(with("    excitation: {type: multisine, tones: 0}\n"),
                  "stages[0].excitation.tones: expected an integer in [1, 10000], got 0");
  REQUIRE_REJECTS(with("    excitation: {type: multisine, amplitude: -1}\n"),
                  "stages[0].excitation.amplitude: expected a number >= 0, got -1");
}

TEST_CASE("rule: noise std >= 0, bounds lower <= upper and given together") {
  REQUIRE_REJECTS(with("    noise: {std: [0, -0.1, 0, 0]}\n"),
                  "cfg/t.yaml:14:22: stages[0].noise.std[1]: expected a number >= 0, got -0.1");
  REQUIRE_REJECTS(
      with("    bounds: {lower: [1, -1], upper: 0}\n"),
      "cfg/t.yaml:14:13: stages[0].bounds: expected lower <= upper, got 1 > 0 for input \"m1.f\"");
  REQUIRE_REJECTS(with("    bounds: {lower: -1}\n"),
                  "cfg/t.yaml:14:13: stages[0].bounds.upper: required key is missing");
}

TEST_CASE("rule: initial_state patterns match a state, ranges are ordered") {
  REQUIRE_REJECTS(
      with("    initial_state:\n      - {states: [\"*.x\", \"m?.q\"], range: [0, 1]}\n"),
      "cfg/t.yaml:15:26: stages[0].initial_state[0].states[1]: expected a plant state or a "
      "pattern matching one");
  REQUIRE_REJECTS(
      with("    initial_state:\n      - {states: [m1.x], range: [1, 0]}\n"),
      "cfg/t.yaml:15:33: stages[0].initial_state[0].range: expected lo <= hi, got [1, 0]");
  REQUIRE_REJECTS(with("    initial_state:\n      - {states: [m1.x]}\n"),
                  "stages[0].initial_state[0].range: required key is missing");
  CHECK(load(with("    initial_state:\n      - {states: [\"m?.*\"], range: [1, 1]}\n"))
            .stages[0]
            .initial_state.size() == 1);
}

TEST_CASE("rule: supervisor LQR weights and gain shapes") {
  REQUIRE_REJECTS(with("    agent: {inputs: [m2.f]}\n    supervisor: {type: lqr, Q: -1, R: 1}\n"),
                  "cfg/t.yaml:15:32: stages[0].supervisor.Q: expected a number >= 0, got -1");
  REQUIRE_REJECTS(with("    supervisor: {type: lqr, Q: 1, R: [1, 0]}\n"),
                  "stages[0].supervisor.R[1]: expected a number > 0, got 0");
  REQUIRE_REJECTS(with("    supervisor: {type: lqr, Q: 1}\n"),
                  "stages[0].supervisor.R: required key is missing");
  REQUIRE_REJECTS(
      with("    agent: {inputs: [m2.f]}\n    supervisor: {type: gains, K: [[1, 2, 3, 4]]}\n"),
      "cfg/t.yaml:15:34: stages[0].supervisor.K: expected a 1x6 matrix (one row per "
      "supervisor input, n + p columns), got 1x4");
  REQUIRE_REJECTS(with("    supervisor: {type: gains, K: [[1, 2, 3, 4, 5, 6]]}\n"),
                  "stages[0].supervisor.K: expected a 0x6 matrix");
  CHECK(std::get<scl::experiment::GainSupervisor>(
            load(with("    supervisor: {type: gains, K: []}\n")).stages[0].supervisor)
            .K.cols() == 6);
  CHECK(load(with("    supervisor: {type: lqr, Q: 1, R: 1}\n")).stages[0].supervisor.index() == 1);
}

TEST_CASE("rule: fatal bounds on existing states with lo < hi") {
  REQUIRE_REJECTS(with("    fatal_bounds:\n      - {state: m3.x, range: [-1, 1]}\n"),
                  "cfg/t.yaml:15:17: stages[0].fatal_bounds[0].state: expected a plant state");
  REQUIRE_REJECTS(
      with("    fatal_bounds:\n      - {state: m2.x, range: [1, 1]}\n"),
      "cfg/t.yaml:15:30: stages[0].fatal_bounds[0].range: expected lo < hi, got [1, 1]");
  REQUIRE_REJECTS(with("    fatal_bounds:\n      - {state: ref, range: [0, 1]}\n"),
                  "stages[0].fatal_bounds[0].state: expected a plant state");
}

TEST_CASE("rule: transfer keys") {
  REQUIRE_REJECTS(with("    transfer: {new_entries: one}\n"),
                  "stages[0].transfer.new_entries: expected one of identity, zero, got \"one\"");
  REQUIRE_REJECTS(with("    transfer: {enable: false}\n"),
                  "stages[0].transfer.enable: unknown key");
}

TEST_CASE("defaults: inherited values report the stage path and the mark in defaults") {
  const std::string yaml = "defaults:\n  dt: 0.01\n  excitation: {type: multisine, f_lo: 0.5}\n" +
                           kBase.substr(0, kBase.size()) + "  - {excitation: {f_lo: -1}}\n";
  // Stage 1 has no plant or task of its own: they come from nowhere, so the stage mapping is
  // blamed; excitation.f_lo comes from the stage, excitation.type from defaults.
  REQUIRE_REJECTS(yaml, "cfg/t.yaml:17:5: stages[1].plant: required key is missing");
  const std::string inherit =
      "defaults:\n  noise: {std: -1}\n  excitation: {type: multisine, f_lo: 0.5, f_hi: 2}\n" +
      kBase;
  REQUIRE_REJECTS(inherit, "cfg/t.yaml:2:16: stages[0].noise.std: expected a number >= 0, got -1");
  // Same type: keys merge (f_hi from defaults is kept).
  const RunSpec merged = load("defaults:\n  excitation: {type: multisine, f_lo: 0.5, f_hi: 2}\n" +
                              with("    excitation: {type: multisine, tones: 3}\n"));
  const auto& ms = std::get<scl::signal::MultisineExcitation>(merged.stages[0].excitation);
  CHECK(ms.f_lo == 0.5);
  CHECK(ms.f_hi == 2);
  CHECK(ms.tones == 3);
  // A different type replaces the mapping whole (no unknown-key error for f_lo).
  const RunSpec replaced = load("defaults:\n  excitation: {type: multisine, f_lo: 0.5}\n" +
                                with("    excitation: {type: gaussian, std: 2}\n"));
  CHECK(std::get<scl::signal::GaussianExcitation>(replaced.stages[0].excitation).std == V{2, 2});
  // Without a type the stage's keys merge into the inherited mapping.
  REQUIRE_REJECTS(
      "defaults:\n  excitation: {type: multisine, f_lo: 0.5}\n" +
          with("    excitation: {std: 2}\n"),
      "cfg/t.yaml:16:18: stages[0].excitation.std: unknown key (allowed: type, amplitude");
  // Lists replace whole.
  const RunSpec lists = load("defaults:\n  initial_state: [{states: [m1.x], range: [0, 1]}]\n" +
                             with("    initial_state: []\n"));
  CHECK(lists.stages[0].initial_state.empty());
}

TEST_CASE("an alias bomb is stopped by the node limit") {
  std::string yaml = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n";
  for (int i = 1; i < 8; ++i)
    yaml += "a" + std::to_string(i) + ": &a" + std::to_string(i) + " [*a" + std::to_string(i - 1) +
            ", *a" + std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
            std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
            std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
            std::to_string(i - 1) + ", *a" + std::to_string(i - 1) + ", *a" +
            std::to_string(i - 1) + "]\n";
  REQUIRE_REJECTS(yaml, "nodes (after expanding aliases)");
}

TEST_CASE("every config in configs/ loads and its resolved form loads back to the same spec") {
  namespace fs = std::filesystem;
  std::size_t count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(fs::path(SCL_SOURCE_DIR) / "configs")) {
    if (entry.path().extension() != ".yaml") continue;
    INFO(entry.path().string());
    const RunSpec s = scl::config::load_file(entry.path().string());
    check_same(s, load_string(s.resolved_yaml, "resolved.yaml"));
    ++count;
  }
  CHECK(count > 0);
}

TEST_CASE("record: levels per stage and in defaults, the commands' default, --record, round-trip") {
  using scl::experiment::RecordLevel;
  using scl::config::LoadOptions;
  const RunSpec plain = load(kBase);
  CHECK(plain.stages[0].record.level == RecordLevel::kFull);
  CHECK(plain.resolved_yaml.find("    record:") == std::string::npos);  // full is left out
  const RunSpec sum = load(with("    record: summary\n"));
  CHECK(sum.stages[0].record.level == RecordLevel::kSummary);
  const RunSpec dec = load(with("    record: {type: decimated, every: 10}\n"));
  CHECK(dec.stages[0].record.level == RecordLevel::kDecimated);
  CHECK(dec.stages[0].record.every == 10);
  CHECK(load(with("    record: {type: full}\n")).stages[0].record.level == RecordLevel::kFull);
  for (const RunSpec* s : {&sum, &dec}) {
    const RunSpec back = load_string(s->resolved_yaml, "resolved.yaml");
    CHECK(back.stages[0].record == s->stages[0].record);
    CHECK(back.resolved_yaml == s->resolved_yaml);
  }
  // defaults, and a stage's own record over them (a scalar over a mapping and back).
  const std::string two = R"(defaults:
  record: {type: decimated, every: 5}
  plant: {type: mass_spring_damper, masses: [{name: m1, m: 1, k: 1, c: 1}]}
  task: {errors: [{state: m1.x}]}
stages:
  - {}
  - {record: summary}
  - {record: full}
)";
  const RunSpec d = load(two);
  CHECK(d.stages[0].record.level == RecordLevel::kDecimated);
  CHECK(d.stages[0].record.every == 5);
  CHECK(d.stages[1].record.level == RecordLevel::kSummary);
  CHECK(d.stages[2].record.level == RecordLevel::kFull);
  // The command's default fills the stages without record:; --record sets every stage.
  LoadOptions sweep;
  sweep.unset_record.level = RecordLevel::kSummary;
  const RunSpec s1 = load_string(kBase, "cfg/t.yaml", {}, sweep);
  CHECK(s1.stages[0].record.level == RecordLevel::kSummary);
  CHECK(s1.resolved_yaml.find("record: summary") != std::string::npos);
  CHECK(load_string(with("    record: full\n"), "cfg/t.yaml", {}, sweep).stages[0].record.level ==
        RecordLevel::kFull);
  LoadOptions flag;
  flag.record = scl::config::parse_record_option("decimated:3");
  const RunSpec f = load_string(two, "cfg/t.yaml", {}, flag);
  for (const auto& st : f.stages) {
    CHECK(st.record.level == RecordLevel::kDecimated);
    CHECK(st.record.every == 3);
  }
  CHECK(scl::config::parse_record_option("summary").level == RecordLevel::kSummary);
  CHECK(scl::config::parse_record_option("full").level == RecordLevel::kFull);
  for (const char* bad : {"", "decimated", "decimated:0", "decimated:x", "decimated:-2",
                          "decimated:100000001", "every_10", "Summary"})
    CHECK_THROWS_WITH(scl::config::parse_record_option(bad),
                      Catch::Contains("--record: expected full, summary or decimated:N"));
  // The recorded-number limit counts the rows a level keeps: 3 stages of 1e8 steps pass at the
  // summary level and decimated every 10, not at full.
  const std::string three = R"(defaults:
  duration: 1e6
  plant: {type: mass_spring_damper, masses: [{name: m1, m: 1, k: 1, c: 1}, {name: m2, m: 1, k: 1, c: 1}]}
  reference: [{name: ref, amplitude: 0.1, frequency: 1, unit: rad/s}]
  task: {errors: [{state: m2.x, reference: ref}]}
stages: [{}, {}, {}]
)";
  CHECK_THAT(error_of(three), Catch::Matchers::Contains("the run records 4.8e+09 numbers"));
  CHECK(error_of(three, {"defaults.record=summary"}).empty());
  CHECK(error_of(three, {"defaults.record={type: decimated, every: 10}"}).empty());
}

TEST_CASE("rule: record forms") {
  const std::string form =
      "expected full, summary or {type: decimated, every: N} with an integer N from 1 to 1e8";
  REQUIRE_REJECTS(with("    record: every_10\n"),
                  "cfg/t.yaml:14:13: stages[0].record: " + form + ", got \"every_10\"");
  REQUIRE_REJECTS(with("    record: decimated\n"), "stages[0].record: " + form);
  REQUIRE_REJECTS(with("    record: [full]\n"), "stages[0].record: " + form);
  REQUIRE_REJECTS(with("    record: {type: decimated}\n"),
                  "stages[0].record.every: required key is missing (" + form + ")");
  REQUIRE_REJECTS(with("    record: {type: decimated, every: 0}\n"),
                  "stages[0].record.every: expected an integer in [1, 100000000], got 0");
  REQUIRE_REJECTS(with("    record: {type: decimated, every: 2.5}\n"), "stages[0].record.every: expected an integer");
  REQUIRE_REJECTS(with("    record: {type: summary, every: 2}\n"),
                  "stages[0].record.every: every is only for type: decimated");
  REQUIRE_REJECTS(with("    record: {type: sparse}\n"),
                  "stages[0].record.type: expected one of full, decimated, summary, got \"sparse\"");
  REQUIRE_REJECTS(with("    record: {type: summary, level: 2}\n"), "stages[0].record.level: unknown key");
}
