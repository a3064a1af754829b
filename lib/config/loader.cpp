// The schema of docs/config-reference.md: document tree -> RunSpec, one reader per section.
#include <array>
#include "common/glob.hpp"
#include "config/loader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>
#include <stdexcept>

#include "common/error.hpp"
#include "config/document.hpp"
#include "config/fields.hpp"
#include "signal/excitation.hpp"

namespace scl::config {
namespace {

using experiment::StageSpec;

// Limits of the reference ("so a typo cannot exhaust memory").
constexpr double kMaxStepsPerStage = 1e8;
constexpr double kMaxRecordedNumbers = 2e9;
constexpr Eigen::Index kMaxKernelDimension = 64;
constexpr std::int64_t kMaxTones = 10000;
constexpr std::int64_t kMaxEpisodes = 1000000000;
constexpr std::size_t kMaxConfigBytes = std::size_t{1} << 20;
constexpr double kMaxSysidSampleFactor = 1e9;  // sysid::IdentifierOptions::is_valid's bound

/// Names of a stage's signals, for the rules that refer to them.
struct Signals {
  std::vector<std::string> states, inputs, references;
  std::vector<std::string> agent_inputs;
};

bool contains(const std::vector<std::string>& names, const std::string& name) {
  for (const auto& n : names)
    if (n == name) return true;
  return false;
}

/// "one of a, b, c" for messages (long lists shortened).
std::string one_of(const std::vector<std::string>& names) {
  constexpr std::size_t kShown = 16;
  std::string out;
  for (std::size_t i = 0; i < names.size() && i < kShown; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > kShown) out += ", ... (" + std::to_string(names.size()) + " in all)";
  return "one of " + out;
}


/// The section `key` of `m`, or an empty mapping standing in for it (so defaults come from one
/// code path). `storage` holds the stand-in.
Field section(const MapField& m, const char* key, Node& storage) {
  if (auto f = m.get(key)) return *f;
  storage = Node{};
  storage.kind = Node::Kind::kMap;
  storage.mark = m.field().node->mark;
  return m.field().child(key, storage);
}

/// Index of the mapping's `type` in `types`; `fallback` when absent (required if npos).
std::size_t read_type(const Field& f, const std::vector<std::string>& types, std::size_t fallback) {
  if (!f.node->is_map()) f.fail("expected a mapping, got " + f.node->describe());
  const Node* t = f.node->find("type");
  if (t == nullptr && fallback == std::string::npos)
    Field{f.node, f.path + ".type"}.fail("required key is missing (expected " + one_of(types) +
                                         ")");
  return t == nullptr ? fallback : read_choice(f.child("type", *t), types);
}

template <class F>
auto wrap_invalid_argument(const Field& f, F&& build) {
  try {
    return build();
  } catch (const std::invalid_argument& e) {
    f.fail(e.what());
  }
}

plant::LtiModel read_msd(const MapField& m, experiment::PlantSpec* out) {
  plant::MsdParams p;
  const Field masses = m.need("masses");
  const std::vector<Field> items = read_list(masses, true);
  // Each mass adds 2 states (and an input), so more masses than this exceed the kernel limit
  // whatever the agent drives; rejected before mass_spring_damper builds a (2N)x(2N) matrix.
  constexpr std::size_t kMaxMasses = (kMaxKernelDimension - 1) / 2;
  if (items.size() > kMaxMasses)
    masses.fail("expected at most " + std::to_string(kMaxMasses) + " masses (2 states each; " +
                "the kernel dimension d = n + p + m_a is limited to " +
                std::to_string(kMaxKernelDimension) + "), got " + std::to_string(items.size()));
  for (const Field& item : items) {
    const MapField mm(item, {"name", "m", "k", "c"});
    plant::Mass mass;
    const Field name = mm.need("name");
    mass.name = read_name(name);
    for (const auto& other : p.masses)
      if (other.name == mass.name) name.fail("duplicate mass name \"" + mass.name + "\"");
    mass.m = read_number(mm.need("m"), Sign::kPositive);
    mass.k = read_number(mm.need("k"));
    mass.c = read_number(mm.need("c"));
    p.masses.push_back(mass);
  }
  *out = p;
  return wrap_invalid_argument(m.field(), [&] { return plant::mass_spring_damper(p); });
}

plant::LtiModel read_lti(const MapField& m, experiment::PlantSpec* out) {
  plant::LtiParams p;
  const Field A = m.need("A");
  p.A = read_matrix(A);
  const auto n = p.A.rows();
  if (n == 0 || p.A.cols() != n)
    A.fail("expected a square non-empty matrix, got " + std::to_string(n) + "x" +
           std::to_string(p.A.cols()));
  const Field B = m.need("B");
  p.B = read_matrix(B);
  if (p.B.rows() != n)
    B.fail("expected " + std::to_string(n) + " rows (one per row of A), got " +
           std::to_string(p.B.rows()));
  if (p.B.cols() == 0) B.fail("expected at least one column, got 0");
  if (auto f = m.get("discrete")) p.discrete = read_bool(*f);
  const auto names = [](const Field& f, Eigen::Index count, const char* per) {
    std::vector<std::string> v = read_names(f);
    if (static_cast<Eigen::Index>(v.size()) != count)
      f.fail("expected " + std::to_string(count) + " names (one per " + per + "), got " +
             std::to_string(v.size()));
    return v;
  };
  if (auto f = m.get("states")) p.state_names = names(*f, n, "row of A");
  if (auto f = m.get("inputs")) p.input_names = names(*f, p.B.cols(), "column of B");
  plant::LtiModel model = wrap_invalid_argument(m.field(), [&] { return plant::make_lti(p); });
  for (std::size_t j = 0; j < model.input_names.size(); ++j) {
    const int i = plant::index_of(model.state_names, model.input_names[j]);
    if (i < 0) continue;
    const auto inputs = m.get("inputs");
    (inputs ? inputs->item(j) : m.need("states").item(static_cast<std::size_t>(i)))
        .fail("name \"" + model.input_names[j] + "\" is both a state and an input name");
  }
  p.state_names = model.state_names;  // defaults made explicit, as in the resolved config
  p.input_names = model.input_names;
  *out = p;
  return model;
}

plant::LtiModel read_quadrotor(const MapField& m, experiment::PlantSpec* out) {
  experiment::QuadrotorSpec q;
  plant::QuadrotorParams& p = q.params;
  if (auto f = m.get("reduced")) p.reduced = read_bool(*f);
  if (auto f = m.get("rotor_inputs")) q.rotor_inputs = read_bool(*f);
  const struct {
    const char* key;
    double* value;
    Sign sign;
  } numbers[] = {{"Ixx", &p.Ixx, Sign::kPositive},
                 {"Iyy", &p.Iyy, Sign::kPositive},
                 {"Izz", &p.Izz, Sign::kPositive},
                 {"mass", &p.mass, Sign::kPositive},
                 {"g", &p.g, Sign::kAny},
                 {"arm_length", &p.arm_length, Sign::kPositive},
                 {"arm_angle_deg", &p.arm_angle_deg, Sign::kAny},
                 {"b", &p.b, Sign::kPositive},
                 {"d", &p.d, Sign::kPositive}};
  for (const auto& num : numbers)
    if (auto f = m.get(num.key)) *num.value = read_number(*f, num.sign);
  *out = q;
  return wrap_invalid_argument(m.field(), [&] {
    return q.rotor_inputs ? plant::quadrotor_rotor_input(p) : plant::quadrotor(p);
  });
}

plant::LtiModel read_plant(const Field& f, experiment::PlantSpec* out) {
  switch (read_type(f, {"mass_spring_damper", "lti", "quadrotor"}, std::string::npos)) {
    case 0:
      return read_msd(MapField(f, {"type", "masses"}), out);
    case 1:
      return read_lti(MapField(f, {"type", "A", "B", "discrete", "states", "inputs"}), out);
    default:
      return read_quadrotor(MapField(f, {"type", "reduced", "rotor_inputs", "Ixx", "Iyy", "Izz",
                                         "mass", "g", "arm_length", "arm_angle_deg", "b", "d"}),
                            out);
  }
}

signal::ReferenceParams read_reference(const Field& f, Signals* sig) {
  signal::ReferenceParams out;
  for (const Field& item : read_list(f)) {
    const MapField m(item, {"name", "amplitude", "frequency", "unit", "phase"});
    signal::Sinusoid s;
    const Field name = m.need("name");
    s.name = read_name(name);
    for (const std::string& r : {s.name, s.name + ".rate"}) {
      if (contains(sig->states, r) || contains(sig->inputs, r))
        name.fail("reference state \"" + r + "\" has the name of a plant signal");
      if (contains(sig->references, r)) name.fail("reference state \"" + r + "\" is defined twice");
      sig->references.push_back(r);
    }
    s.amplitude = read_number(m.need("amplitude"));
    const double frequency = read_number(m.need("frequency"), Sign::kNonNegative);
    const bool hz = read_choice(m.need("unit"), {"rad/s", "Hz"}) == 1;
    s.omega = hz ? 2.0 * M_PI * frequency : frequency;
    if (auto ph = m.get("phase")) {
      if (ph->node->kind == Node::Kind::kSequence) {
        std::tie(s.phase_lo, s.phase_hi) = read_range(*ph, false);
      } else {
        s.phase_lo = s.phase_hi = read_number(*ph);
      }
    }
    out.sinusoids.push_back(s);
  }
  return out;
}

void read_agent(const Field& f, StageSpec* s, Signals* sig, std::optional<Field>* initial_policy) {
  const MapField m(f, {"inputs", "algorithm", "discount", "sample_factor", "max_condition",
                       "learning", "initial_kernel", "constant_feature", "estimator",
                       "instrument", "forgetting", "sweeps", "sweep_tolerance", "update_every",
                       "initial_policy"});
  sig->agent_inputs = sig->inputs;
  if (auto in = m.get("inputs")) {
    sig->agent_inputs = read_names(*in);
    if (sig->agent_inputs.empty()) in->fail("expected a non-empty list of plant inputs, got []");
    for (std::size_t j = 0; j < sig->agent_inputs.size(); ++j)
      if (!contains(sig->inputs, sig->agent_inputs[j]))
        in->item(j).fail("expected a plant input (" + one_of(sig->inputs) + "), got \"" +
                         sig->agent_inputs[j] + "\"");
  }
  s->task.agent_inputs = sig->agent_inputs;
  if (auto a = m.get("algorithm"))
    s->learner.algorithm =
        std::array{agent::Algorithm::kValueIteration, agent::Algorithm::kPolicyIteration,
                   agent::Algorithm::kModelBased}[static_cast<std::size_t>(
            read_choice(*a, {"vi", "pi", "model_based"}))];
  if (auto d = m.get("discount")) {
    s->task.discount = read_number(*d);
    if (!(s->task.discount > 0.0 && s->task.discount <= 1.0))
      d->fail("expected a number in (0, 1], got " + d->node->scalar);
  }
  const auto at_least_one = [](const Field& v) {
    const double x = read_number(v);
    if (!(x >= 1.0)) v.fail("expected a number >= 1, got " + v.node->scalar);
    return x;
  };
  if (auto v = m.get("sample_factor")) {
    s->learner.sample_factor = at_least_one(*v);
    // The learner allocates one regressor row per sample of an epoch: bound it like the steps.
    const double d = static_cast<double>(sig->states.size() + sig->references.size() +
                                         sig->agent_inputs.size());
    const double rows = s->learner.sample_factor * (d * (d + 1) / 2 + 1);
    if (!(rows <= kMaxStepsPerStage))
      v->fail("expected a number with sample_factor x (d(d+1)/2 + 1) <= 1e8 (epoch samples, d = " +
              format_number(d) + "), got " + v->node->scalar);
  }
  if (auto v = m.get("max_condition")) s->learner.max_condition = at_least_one(*v);
  if (auto v = m.get("constant_feature")) s->learner.constant_feature = read_bool(*v);
  if (auto v = m.get("learning")) s->learner.learning = read_bool(*v);
  if (auto v = m.get("estimator"))
    s->learner.estimator = read_choice(*v, {"all_data", "epoch"}) == 0 ? agent::Estimator::kAllData
                                                                      : agent::Estimator::kEpoch;
  if (auto v = m.get("instrument"))
    s->learner.instrument = std::array{agent::Instrument::kLagged, agent::Instrument::kNone,
                                       agent::Instrument::kLagged2sls}[static_cast<std::size_t>(
        read_choice(*v, {"lagged", "none", "lagged_2sls"}))];
  if (auto v = m.get("forgetting")) {
    s->learner.forgetting = read_number(*v, Sign::kPositive);
    if (!(s->learner.forgetting <= 1.0))
      v->fail("expected a factor in (0, 1], got " + format_number(s->learner.forgetting));
  }
  if (auto v = m.get("sweeps")) {
    if (v->node->kind == Node::Kind::kScalar && v->node->scalar == "auto")
      s->learner.sweeps = 0;
    else
      s->learner.sweeps = static_cast<int>(read_integer(*v, 1, 100000));
  }
  if (auto v = m.get("sweep_tolerance")) {
    s->learner.sweep_tolerance = read_number(*v);
    if (!(s->learner.sweep_tolerance >= 0.0 && s->learner.sweep_tolerance < 1.0))
      v->fail("expected a number in [0, 1), got " + v->node->scalar);
  }
  if (auto v = m.get("update_every"))
    s->learner.update_every = static_cast<int>(read_integer(*v, 0, 1000000000));
  *initial_policy = m.get("initial_policy");
  if (auto v = m.get("initial_kernel"))
    s->initial_kernel = read_choice(*v, {"identity", "zero"}) == 0
                            ? experiment::NewEntries::kIdentity
                            : experiment::NewEntries::kZero;
}

/// "a, b, c" for messages.
std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

std::string shape(const Eigen::MatrixXd& M) {
  return std::to_string(M.rows()) + "x" + std::to_string(M.cols());
}

/// A list of distinct names, each one of `allowed` (`what` names them in the message).
std::vector<std::string> read_signal_names(const Field& f, const std::vector<std::string>& allowed,
                                           const std::string& what) {
  std::vector<std::string> names = read_names(f);
  if (names.empty()) f.fail("expected a non-empty list of " + what + ", got []");
  for (std::size_t j = 0; j < names.size(); ++j)
    if (!contains(allowed, names[j]))
      f.item(j).fail("expected " + what + " (" + one_of(allowed) + "), got \"" + names[j] + "\"");
  return names;
}

/// The supervisor's gain on the true discrete model, as experiment::supervisor_gain forms it
/// (which the loader does not link), for the prior model's optimum.
Eigen::MatrixXd supervisor_gain_for_check(const experiment::SupervisorSpec& spec,
                                          const agent::LqtTask& task) {
  const auto ms = static_cast<Eigen::Index>(task.supervisor_inputs.size());
  Eigen::MatrixXd Ks = Eigen::MatrixXd::Zero(ms, task.n + task.p);
  if (ms == 0) return Ks;
  if (const auto* lqr = std::get_if<experiment::LqrSupervisor>(&spec)) {
    const Eigen::MatrixXd Q = signal::broadcast(lqr->Q, task.n, "supervisor.Q").asDiagonal();
    const Eigen::MatrixXd R = signal::broadcast(lqr->R, task.m, "supervisor.R").asDiagonal();
    agent::supervisor_lqr(task, Q, R, &Ks);
  } else if (const auto* g = std::get_if<experiment::GainSupervisor>(&spec)) {
    Ks = g->K;
  }
  return Ks;
}

/// agent.initial_policy, read after the rest of the stage (a prior model's optimum needs the
/// task, the reference and the supervisor). `model` is the stage's true plant as configured.
void read_initial_policy(const Field& f, StageSpec* s, const Signals& sig,
                         const plant::LtiModel& model) {
  std::vector<std::string> X = sig.states;
  X.insert(X.end(), sig.references.begin(), sig.references.end());
  std::vector<std::string> Z = X;
  Z.insert(Z.end(), sig.agent_inputs.begin(), sig.agent_inputs.end());
  switch (read_type(f, {"none", "gain", "kernel", "prior_model"}, 0)) {
    case 0:
      (void)MapField(f, {"type"});
      s->initial_policy = experiment::NoInitialPolicy{};
      return;
    case 1: {
      const MapField m(f, {"type", "K", "inputs", "states"});
      experiment::InitialGain g;
      g.inputs = sig.agent_inputs;
      g.states = X;
      if (auto v = m.get("inputs")) g.inputs = read_signal_names(*v, sig.agent_inputs, "agent inputs");
      if (auto v = m.get("states"))
        g.states = read_signal_names(*v, X, "plant or reference states");
      const Field K = m.need("K");
      g.K = read_matrix(K);
      if (g.K.rows() != static_cast<Eigen::Index>(g.inputs.size()) ||
          g.K.cols() != static_cast<Eigen::Index>(g.states.size()))
        K.fail("expected a " + std::to_string(g.inputs.size()) + "x" + std::to_string(g.states.size()) +
               " matrix, u_a = -K [x; r]: one row per agent input (" + joined(g.inputs) +
               "), one column per state (" + joined(g.states) +
               "); name other rows or columns with `inputs` and `states`; got " + shape(g.K));
      s->initial_policy = g;
      return;
    }
    case 2: {
      const MapField m(f, {"type", "H", "signals"});
      experiment::InitialKernel k;
      k.signals = Z;
      if (auto v = m.get("signals")) {
        k.signals = read_signal_names(*v, Z, "kernel signals (plant states, reference states, agent inputs)");
        for (const auto& u : sig.agent_inputs)
          if (!contains(k.signals, u))
            v->fail("expected every agent input among the signals (H_uu defines the policy), \"" + u +
                    "\" is missing");
      }
      const Field H = m.need("H");
      k.H = read_matrix(H);
      const auto d = static_cast<Eigen::Index>(k.signals.size());
      if (k.H.rows() != d || k.H.cols() != d)
        H.fail("expected a " + std::to_string(d) + "x" + std::to_string(d) +
               " symmetric matrix, q = Z'HZ, one row and column per signal (" + joined(k.signals) +
               "); name a subset with `signals`; got " + shape(k.H));
      const double scale = std::max(1.0, k.H.cwiseAbs().maxCoeff());
      if (!((k.H - k.H.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale))
        H.fail("expected a symmetric matrix, got H != H'");
      k.H = 0.5 * (k.H + k.H.transpose());
      Eigen::MatrixXd Huu(sig.agent_inputs.size(), sig.agent_inputs.size());
      for (std::size_t a = 0; a < sig.agent_inputs.size(); ++a)
        for (std::size_t b = 0; b < sig.agent_inputs.size(); ++b)
          Huu(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) =
              k.H(plant::index_of(k.signals, sig.agent_inputs[a]), plant::index_of(k.signals, sig.agent_inputs[b]));
      if (Huu.llt().info() != Eigen::Success)
        H.fail("expected the block of the agent inputs (H_uu) to be positive definite: the policy is "
               "K = H_uu^-1 H_uX");
      s->initial_policy = k;
      return;
    }
    default: {
      const MapField m(f, {"type", "A", "B", "discrete"});
      experiment::PriorModelPolicy pm;
      const auto n = static_cast<Eigen::Index>(sig.states.size());
      const auto mi = static_cast<Eigen::Index>(sig.inputs.size());
      const Field A = m.need("A");
      pm.A = read_matrix(A);
      if (pm.A.rows() != n || pm.A.cols() != n)
        A.fail("expected a " + std::to_string(n) + "x" + std::to_string(n) +
               " matrix, one row and column per plant state (" + joined(sig.states) + "), got " + shape(pm.A));
      const Field B = m.need("B");
      pm.B = read_matrix(B);
      if (pm.B.rows() != n || pm.B.cols() != mi)
        B.fail("expected a " + std::to_string(n) + "x" + std::to_string(mi) +
               " matrix, one row per plant state (" + joined(sig.states) + "), one column per plant input (" +
               joined(sig.inputs) + "), got " + shape(pm.B));
      if (auto v = m.get("discrete")) pm.discrete = read_bool(*v);
      // The prior's optimum must exist, or the stage could not start (found before any work).
      const agent::Optimum opt = wrap_invalid_argument(f, [&] {
        const plant::LtiModel plant_d = plant::discretise(model, s->dt);
        const signal::Reference ref(s->reference, s->dt);
        const agent::LqtTask task = agent::make_lqt_task(plant_d, ref, s->task);
        plant::LtiParams prior;
        prior.A = pm.A;
        prior.B = pm.B;
        prior.discrete = pm.discrete;
        return agent::prior_model_optimum(task, prior, s->dt, supervisor_gain_for_check(s->supervisor, task));
      });
      if (!opt.ok())
        f.fail("the prior model's discounted LQT has no solution (" + opt.dare.message +
               "): check A and B (the prior must be stabilisable), or give a gain (type: gain)");
      s->initial_policy = pm;
      return;
    }
  }
}

void read_task(const Field& f, StageSpec* s, const Signals& sig) {
  const MapField m(f, {"errors", "input_weight"});
  for (const Field& item : read_list(m.need("errors"), true)) {
    const MapField em(item, {"state", "reference", "weight"});
    agent::ErrorTerm term;
    const Field state = em.need("state");
    term.state = read_name(state);
    if (!contains(sig.states, term.state))
      state.fail("expected a plant state (" + one_of(sig.states) + "), got \"" + term.state + "\"");
    if (auto r = em.get("reference")) {
      term.reference = read_name(*r);
      if (!contains(sig.references, term.reference))
        r->fail(sig.references.empty()
                    ? "the stage has no reference, got \"" + term.reference + "\""
                    : "expected a reference state (" + one_of(sig.references) + "), got \"" +
                          term.reference + "\"");
    }
    if (auto w = em.get("weight")) term.weight = read_number(*w, Sign::kNonNegative);
    s->task.errors.push_back(term);
  }
  s->task.input_weight = std::vector<double>(sig.agent_inputs.size(), 1.0);
  if (auto w = m.get("input_weight"))
    s->task.input_weight = read_values(*w, sig.agent_inputs.size(), "agent input", Sign::kPositive);
}

signal::ExcitationParams read_excitation(const Field& f, double dt, std::size_t m_inputs) {
  switch (read_type(f, {"none", "gaussian", "multisine"}, 1)) {
    case 0:
      (void)MapField(f, {"type"});
      return signal::NoExcitation{};
    case 1: {
      const MapField m(f, {"type", "mean", "std"});
      signal::GaussianExcitation g;
      g.mean = std::vector<double>(m_inputs, 0.0);
      g.std = std::vector<double>(m_inputs, 1.0);
      if (auto v = m.get("mean")) g.mean = read_values(*v, m_inputs, "plant input");
      if (auto v = m.get("std"))
        g.std = read_values(*v, m_inputs, "plant input", Sign::kNonNegative);
      return g;
    }
    default: {
      const MapField m(f, {"type", "amplitude", "f_lo", "f_hi", "tones"});
      signal::MultisineExcitation ms;
      ms.amplitude = std::vector<double>(m_inputs, ms.amplitude.at(0));
      if (auto v = m.get("amplitude"))
        ms.amplitude = read_values(*v, m_inputs, "plant input", Sign::kNonNegative);
      if (auto v = m.get("f_lo")) ms.f_lo = read_number(*v, Sign::kPositive);
      const auto f_hi = m.get("f_hi");
      const Field hi = f_hi ? *f_hi : Field{f.node, f.path + ".f_hi"};
      if (f_hi) ms.f_hi = read_number(hi);
      if (!(ms.f_hi >= ms.f_lo))
        hi.fail("expected a number >= f_lo (" + format_number(ms.f_lo) + "), got " +
                format_number(ms.f_hi));
      if (!(ms.f_hi < 0.5 / dt))
        hi.fail("expected a number below the Nyquist frequency 1/(2 dt) = " +
                format_number(0.5 / dt) + " Hz, got " + format_number(ms.f_hi));
      if (auto v = m.get("tones")) ms.tones = static_cast<int>(read_integer(*v, 1, kMaxTones));
      return ms;
    }
  }
}

experiment::NoiseSpec read_noise(const Field& f, std::size_t n) {
  const MapField m(f, {"mean", "std"});
  experiment::NoiseSpec out{std::vector<double>(n, 0.0), std::vector<double>(n, 0.0)};
  if (auto v = m.get("mean")) out.mean = read_values(*v, n, "plant state");
  if (auto v = m.get("std")) out.std = read_values(*v, n, "plant state", Sign::kNonNegative);
  return out;
}

experiment::BoundsSpec read_bounds(const Field& f, const Signals& sig) {
  const MapField m(f, {"lower", "upper"});
  experiment::BoundsSpec out;
  const auto lower = m.get("lower");
  const auto upper = m.get("upper");
  if (!lower && !upper) return out;  // unbounded
  if (!lower || !upper)
    Field{f.node, f.path + (lower ? ".upper" : ".lower")}.fail(
        "required key is missing (lower and upper go together)");
  out.lower = read_values(*lower, sig.inputs.size(), "plant input");
  out.upper = read_values(*upper, sig.inputs.size(), "plant input");
  for (std::size_t i = 0; i < sig.inputs.size(); ++i)
    if (!(out.lower[i] <= out.upper[i]))
      f.fail("expected lower <= upper, got " + format_number(out.lower[i]) + " > " +
             format_number(out.upper[i]) + " for input \"" + sig.inputs[i] + "\"");
  return out;
}

std::vector<experiment::InitialRange> read_initial_state(const Field& f, const Signals& sig) {
  std::vector<experiment::InitialRange> out;
  for (const Field& item : read_list(f)) {
    const MapField m(item, {"states", "range"});
    experiment::InitialRange r;
    const Field states = m.need("states");
    r.states = read_names(states);
    if (r.states.empty()) states.fail("expected a non-empty list of state names, got []");
    for (std::size_t j = 0; j < r.states.size(); ++j) {
      bool matched = false;
      for (const auto& s : sig.states)
        matched = matched || glob_match(r.states[j].c_str(), s.c_str());
      if (!matched)
        states.item(j).fail("expected a plant state or a pattern matching one (" +
                            one_of(sig.states) + "), got \"" + r.states[j] + "\"");
    }
    std::tie(r.lower, r.upper) = read_range(m.need("range"), false);
    out.push_back(r);
  }
  return out;
}

experiment::SupervisorSpec read_supervisor(const Field& f, const Signals& sig) {
  switch (read_type(f, {"none", "lqr", "gains"}, 0)) {
    case 0:
      (void)MapField(f, {"type"});
      return experiment::NoSupervisor{};
    case 1: {
      const MapField m(f, {"type", "Q", "R"});
      return experiment::LqrSupervisor{
          read_values(m.need("Q"), sig.states.size(), "plant state", Sign::kNonNegative),
          read_values(m.need("R"), sig.inputs.size(), "plant input", Sign::kPositive)};
    }
    default: {
      const MapField m(f, {"type", "K"});
      const Field kf = m.need("K");
      Eigen::MatrixXd K = read_matrix(kf);
      const auto rows = static_cast<Eigen::Index>(sig.inputs.size() - sig.agent_inputs.size());
      const auto cols = static_cast<Eigen::Index>(sig.states.size() + sig.references.size());
      if (rows == 0 && K.size() == 0) K.resize(0, cols);
      if (K.rows() != rows || K.cols() != cols)
        kf.fail("expected a " + std::to_string(rows) + "x" + std::to_string(cols) +
                " matrix (one row per supervisor input, n + p columns), got " +
                std::to_string(K.rows()) + "x" + std::to_string(K.cols()));
      return experiment::GainSupervisor{K};
    }
  }
}

std::vector<experiment::FatalBound> read_fatal_bounds(const Field& f, const Signals& sig) {
  std::vector<experiment::FatalBound> out;
  for (const Field& item : read_list(f)) {
    const MapField m(item, {"state", "range"});
    experiment::FatalBound b;
    const Field state = m.need("state");
    b.state = read_name(state);
    if (!contains(sig.states, b.state))
      state.fail("expected a plant state (" + one_of(sig.states) + "), got \"" + b.state + "\"");
    std::tie(b.lower, b.upper) = read_range(m.need("range"), true);
    out.push_back(b);
  }
  return out;
}

experiment::TransferSpec read_transfer(const Field& f) {
  const MapField m(f, {"enabled", "new_entries", "new_inputs_from_supervisor", "map_rotor_speeds",
                       "hold"});
  experiment::TransferSpec t;
  if (auto v = m.get("enabled")) t.enabled = read_bool(*v);
  if (auto v = m.get("new_entries"))
    t.new_entries = read_choice(*v, {"identity", "zero"}) == 0 ? experiment::NewEntries::kIdentity
                                                               : experiment::NewEntries::kZero;
  if (auto v = m.get("new_inputs_from_supervisor")) t.new_inputs_from_supervisor = read_bool(*v);
  if (auto v = m.get("map_rotor_speeds")) t.map_rotor_speeds = read_bool(*v);
  if (auto v = m.get("hold"))
    t.hold = static_cast<experiment::HoldSpec>(read_choice(*v, {"none", "new_inputs", "policy"}));
  return t;
}

// Names or patterns, each matching at least one of `a` or `b`.
std::vector<std::string> read_patterns(const Field& f, const std::vector<std::string>& a,
                                       const std::vector<std::string>& b, const char* what) {
  std::vector<std::string> out = read_names(f);
  if (out.empty()) f.fail(std::string("expected a non-empty list of ") + what + " names, got []");
  for (std::size_t j = 0; j < out.size(); ++j) {
    bool matched = false;
    for (const auto* names : {&a, &b})
      for (const auto& s : *names) matched = matched || glob_match(out[j].c_str(), s.c_str());
    if (!matched)
      f.item(j).fail(std::string("expected a ") + what + " or a pattern matching one, got \"" +
                     out[j] + "\"");
  }
  return out;
}

experiment::CarrySpec read_carry(const Field& f, const Signals& sig) {
  const MapField m(f, {"enabled", "margin", "new_radius", "bounds"});
  experiment::CarrySpec c;
  if (auto v = m.get("enabled")) c.enabled = read_bool(*v);
  if (auto v = m.get("margin")) c.margin = read_number(*v, Sign::kNonNegative);
  if (auto v = m.get("new_radius")) c.new_radius = read_number(*v, Sign::kNonNegative);
  if (auto v = m.get("bounds"))
    for (const Field& item : read_list(*v)) {
      const MapField b(item, {"rows", "cols", "range"});
      experiment::PriorBound pb;
      pb.rows = read_patterns(b.need("rows"), sig.states, {}, "plant state");
      pb.cols = read_patterns(b.need("cols"), sig.states, sig.inputs, "plant state or input");
      std::tie(pb.lower, pb.upper) = read_range(b.need("range"), false);
      c.bounds.push_back(pb);
    }
  return c;
}

experiment::SysidSpec read_sysid(const Field& f, const Signals& sig) {
  const MapField m(f, {"enabled", "estimator", "window", "window_length", "forgetting",
                       "sample_factor", "bound", "lambda", "record_every", "update_every", "carry"});
  experiment::SysidSpec s;
  auto& o = s.options;
  if (auto v = m.get("enabled")) s.enabled = read_bool(*v);
  if (auto v = m.get("window"))
    o.window = static_cast<sysid::Window>(read_choice(*v, {"growing", "sliding", "forgetting"}));
  if (auto v = m.get("window_length")) o.window_length = static_cast<int>(read_integer(*v, 1, 100000000));
  if (auto v = m.get("forgetting")) {
    o.forgetting = read_number(*v, Sign::kPositive);
    if (!(o.forgetting <= 1.0)) v->fail("expected a factor in (0, 1], got " + format_number(o.forgetting));
  }
  if (auto v = m.get("sample_factor")) {
    o.sample_factor = read_number(*v, Sign::kPositive);
    if (!(o.sample_factor >= 1.0 && o.sample_factor <= kMaxSysidSampleFactor))
      v->fail("expected a number in [1, 1e9], got " + format_number(o.sample_factor));
  }
  if (auto v = m.get("bound"))
    o.bound = read_choice(*v, {"uniform", "normal"}) == 0 ? sysid::BoundType::kUniform : sysid::BoundType::kNormal;
  if (auto v = m.get("lambda")) o.lambda = read_number(*v, Sign::kPositive);
  if (auto v = m.get("record_every")) s.record_every = static_cast<int>(read_integer(*v, 1, 1000000000));
  if (auto v = m.get("update_every")) o.update_every = static_cast<int>(read_integer(*v, 1, 1000000000));
  if (auto v = m.get("carry")) s.carry = read_carry(*v, sig);
  if (auto v = m.get("estimator")) {
    const bool scalar = v->node->kind == Node::Kind::kScalar;
    if (scalar && v->node->scalar == "least_squares") {
      o.estimator = sysid::Estimator::kLeastSquares;
    } else if (scalar && v->node->scalar == "instrumental") {
      o.estimator = sysid::Estimator::kInstrumental;
    } else {
      v->fail("expected least_squares or instrumental, got " + v->node->describe());
    }
  }
  if (o.estimator == sysid::Estimator::kInstrumental && o.window != sysid::Window::kGrowing)
    (m.get("window") ? *m.get("window") : f)
        .fail("the instrumental estimator supports the growing window only, got " +
              std::string(o.window == sysid::Window::kSliding ? "sliding" : "forgetting"));
  const std::size_t needed = std::max(sig.states.size() + sig.inputs.size(), sig.references.size());
  if (o.window == sysid::Window::kSliding && static_cast<std::size_t>(o.window_length) <= needed)
    (m.get("window_length") ? *m.get("window_length") : f)
        .fail("a sliding window needs more than n + m (and p) = " + std::to_string(needed) +
              " samples, got " + std::to_string(o.window_length));
  return s;
}

experiment::SafetySpec read_safety(const Field& f, const Signals& sig,
                                   const std::vector<experiment::FatalBound>& fatal) {
  if (read_type(f, {"none", "sherpa"}, 0) == 0) {
    (void)MapField(f, {"type"});
    return experiment::NoSafety{};
  }
  const MapField m(f, {"type", "restricted", "sensor_reach", "closeness", "horizon", "backup_tries",
                       "action_tries", "max_backups", "perturbation", "random_probability",
                       "keep_excitation", "excitation_sigmas", "noise_in_initial", "noise_sigmas",
                       "include_supervisor", "model_backup", "model_backup_every", "last_resort",
                       "excite_last_resort", "last_resort_search_every", "sets", "zonotope_order",
                       "closeness_search"});
  if (sig.inputs.size() > 63)
    f.fail("the sherpa filter supports at most 63 plant inputs, got " +
           std::to_string(sig.inputs.size()));
  experiment::SherpaSpec s;
  const Field restricted = m.need("restricted");
  s.restricted = read_names(restricted);
  if (s.restricted.empty()) restricted.fail("expected at least one restricted state, got []");
  for (std::size_t j = 0; j < s.restricted.size(); ++j) {
    bool bounded = false;
    for (const auto& b : fatal) bounded = bounded || b.state == s.restricted[j];
    if (!contains(sig.states, s.restricted[j]))
      restricted.item(j).fail("expected a plant state (" + one_of(sig.states) + "), got \"" + s.restricted[j] + "\"");
    if (!bounded)
      restricted.item(j).fail("restricted state \"" + s.restricted[j] + "\" has no entry in fatal_bounds");
  }
  if (auto v = m.get("sensor_reach"))
    s.sensor_reach = read_values(*v, s.restricted.size(), "restricted state", Sign::kNonNegative);
  const Field closeness = m.need("closeness");
  for (const Field& item : read_list(closeness, true)) {
    const MapField c(item, {"states", "delta"});
    experiment::ClosenessRange r;
    const Field states = c.need("states");
    r.states = read_names(states);
    if (r.states.empty()) states.fail("expected a non-empty list of state names, got []");
    for (std::size_t j = 0; j < r.states.size(); ++j) {
      bool matched = false;
      for (const auto& st : sig.states) matched = matched || glob_match(r.states[j].c_str(), st.c_str());
      for (const auto& st : sig.references) matched = matched || glob_match(r.states[j].c_str(), st.c_str());
      if (!matched)
        states.item(j).fail("expected a plant or reference state or a pattern matching one, got \"" + r.states[j] + "\"");
    }
    r.delta = read_number(c.need("delta"), Sign::kPositive);
    s.closeness.push_back(r);
  }
  if (auto v = m.get("horizon")) {
    const auto [lo, hi] = read_range(*v, false);
    if (!(lo >= 1 && hi <= 10000 && lo == static_cast<int>(lo) && hi == static_cast<int>(hi)))
      v->fail("expected [h_min, h_max] with integers 1 <= h_min <= h_max <= 10000");
    s.h_min = static_cast<int>(lo);
    s.h_max = static_cast<int>(hi);
  }
  if (auto v = m.get("backup_tries")) s.backup_tries = static_cast<int>(read_integer(*v, 1, 10000));
  if (auto v = m.get("action_tries")) s.action_tries = static_cast<int>(read_integer(*v, 0, 10000));
  if (auto v = m.get("max_backups")) s.max_backups = static_cast<int>(read_integer(*v, 1, 10000));
  if (auto v = m.get("perturbation")) s.perturbation = read_number(*v, Sign::kNonNegative);
  if (auto v = m.get("random_probability")) {
    s.random_probability = read_number(*v, Sign::kNonNegative);
    if (!(s.random_probability <= 1.0)) v->fail("expected a probability in [0, 1], got " + format_number(s.random_probability));
  }
  if (auto v = m.get("keep_excitation")) s.keep_excitation = read_bool(*v);
  if (auto v = m.get("excitation_sigmas")) s.excitation_sigmas = read_number(*v, Sign::kNonNegative);
  if (auto v = m.get("noise_in_initial")) s.noise_in_initial = read_bool(*v);
  if (auto v = m.get("noise_sigmas")) s.noise_sigmas = read_number(*v, Sign::kNonNegative);
  if (auto v = m.get("include_supervisor")) s.include_supervisor = read_bool(*v);
  if (auto v = m.get("model_backup")) s.model_backup = read_bool(*v);
  if (auto v = m.get("excite_last_resort")) s.excite_last_resort = read_bool(*v);
  if (auto v = m.get("last_resort_search_every"))
    s.last_resort_search_every = static_cast<int>(read_integer(*v, 1, 1000000));
  if (auto v = m.get("model_backup_every")) s.model_backup_every = static_cast<int>(read_integer(*v, 1, 1000000));
  if (auto v = m.get("sets"))
    s.sets = static_cast<experiment::SetsSpec>(read_choice(*v, {"interval", "zonotope"}));
  if (auto v = m.get("zonotope_order")) s.zonotope_order = static_cast<int>(read_integer(*v, 1, 100));
  if (auto v = m.get("closeness_search"))
    s.closeness_search =
        static_cast<experiment::ClosenessSearchSpec>(read_choice(*v, {"cell", "neighbours"}));
  if (auto v = m.get("last_resort")) {
    s.last_resort = static_cast<experiment::LastResortSpec>(
        read_choice(*v, {"backup_gain", "zero", "pass_through", "model_gain", "held_policy"}));
    if (s.last_resort == experiment::LastResortSpec::kModelGain && !s.model_backup)
      v->fail("expected backup_gain, zero, pass_through or held_policy (model_gain needs model_backup: true), got model_gain");
  }
  return s;
}

constexpr const char* kRecordForm =
    "expected full, summary or {type: decimated, every: N} with an integer N from 1 to 1e8";

/// `record`: full | summary | {type: full | summary} | {type: decimated, every: N}.
experiment::RecordSpec read_record(const Field& f) {
  using experiment::RecordLevel;
  experiment::RecordSpec r;
  if (f.node->is_map()) {
    const MapField m(f, {"type", "every"});
    const Field type = m.need("type");
    if (type.node->kind != Node::Kind::kScalar)
      type.fail(std::string(kRecordForm) + ", got " + type.node->describe());
    r.level = static_cast<RecordLevel>(read_choice(type, {"full", "decimated", "summary"}));
    if (auto v = m.get("every")) {
      if (r.level != RecordLevel::kDecimated)
        v->fail(std::string("every is only for type: decimated (") + kRecordForm + ")");
      r.every = read_integer(*v, 1, 100000000);
    } else if (r.level == RecordLevel::kDecimated) {
      Field{f.node, f.path + ".every"}.fail(std::string("required key is missing (") + kRecordForm + ")");
    }
    return r;
  }
  if (f.node->kind == Node::Kind::kScalar && f.node->scalar == "full") return r;
  if (f.node->kind == Node::Kind::kScalar && f.node->scalar == "summary") {
    r.level = RecordLevel::kSummary;
    return r;
  }
  f.fail(std::string(kRecordForm) + ", got " + f.node->describe());
}

/// Numbers a stage keeps per recorded row of its per-step series: t, x, x_meas, r, u, u_agent,
/// cost.
double numbers_per_row(const Signals& sig) {
  return static_cast<double>(2 * sig.states.size() + sig.references.size() +
                             2 * sig.inputs.size() + 2);
}

/// Reads stage `index`; returns the numbers it records per row of its per-step series (for the
/// per-run limit, which counts the rows its record level keeps).
double read_stage(const Field& f, std::size_t index, const LoadOptions& options, StageSpec* s) {
  const MapField m(
      f, {"name", "dt", "duration", "episodes", "plant", "reference", "agent", "task", "excitation",
          "noise", "bounds", "initial_state", "supervisor", "fatal_bounds", "transfer",
          "rmse_after", "sysid", "safety", "divergence_limit", "record"});
  Node storage;
  s->name = "stage" + std::to_string(index);
  if (auto v = m.get("name")) s->name = read_name(*v);
  if (auto v = m.get("dt")) s->dt = read_number(*v, Sign::kPositive);
  const auto given = m.get("duration");
  const Field duration = given.value_or(Field{f.node, f.path + ".duration"});
  if (given) s->duration = read_number(duration, Sign::kPositive);
  if (auto v = m.get("episodes")) s->episodes = static_cast<int>(read_integer(*v, 1, kMaxEpisodes));
  if (auto v = m.get("rmse_after")) {
    s->rmse_after = read_number(*v, Sign::kNonNegative);
    if (!(s->rmse_after < s->duration))
      v->fail("expected a time before the end of the episode (duration " + format_number(s->duration) +
              "), got " + format_number(s->rmse_after));
  }
  if (auto v = m.get("divergence_limit")) s->divergence_limit = read_number(*v, Sign::kPositive);
  const double steps = s->episodes * (s->duration / s->dt);
  if (!(steps <= kMaxStepsPerStage))
    duration.fail("episodes x duration / dt = " + fmt::format("{:.3g}", steps) +
                  " steps, more than the limit of 1e8 per stage");
  if (s->steps() < 1)
    duration.fail("expected at least one step of dt = " + format_number(s->dt) + ", got " +
                  format_number(s->duration));

  Signals sig;
  const plant::LtiModel model = read_plant(m.need("plant"), &s->plant);
  sig.states = model.state_names;
  sig.inputs = model.input_names;
  if (auto v = m.get("reference")) s->reference = read_reference(*v, &sig);
  std::optional<Field> initial_policy;  // read last: a prior model needs the whole stage
  read_agent(section(m, "agent", storage), s, &sig, &initial_policy);
  const auto n = sig.states.size(), p = sig.references.size(), mi = sig.inputs.size();
  const auto d = static_cast<Eigen::Index>(n + p + sig.agent_inputs.size());
  if (d > kMaxKernelDimension)
    f.fail("kernel dimension d = n + p + m_a = " + std::to_string(n) + " + " + std::to_string(p) +
           " + " + std::to_string(sig.agent_inputs.size()) + " = " + std::to_string(d) +
           ", more than the limit of " + std::to_string(kMaxKernelDimension));
  read_task(m.need("task"), s, sig);
  s->excitation = read_excitation(section(m, "excitation", storage), s->dt, mi);
  s->noise = read_noise(section(m, "noise", storage), n);
  s->bounds = read_bounds(section(m, "bounds", storage), sig);
  if (auto v = m.get("initial_state")) s->initial_state = read_initial_state(*v, sig);
  s->supervisor = read_supervisor(section(m, "supervisor", storage), sig);
  if (auto v = m.get("fatal_bounds")) s->fatal_bounds = read_fatal_bounds(*v, sig);
  s->transfer = read_transfer(section(m, "transfer", storage));
  s->sysid = read_sysid(section(m, "sysid", storage), sig);
  s->safety = read_safety(section(m, "safety", storage), sig, s->fatal_bounds);
  if (std::holds_alternative<experiment::SherpaSpec>(s->safety)) {
    if (s->bounds.lower.empty())
      f.fail("safety: sherpa needs input bounds (bounds.lower, bounds.upper)");
  }
  if (initial_policy) read_initial_policy(*initial_policy, s, sig, model);
  s->record = options.unset_record;
  if (auto v = m.get("record")) s->record = read_record(*v);
  if (options.record) s->record = *options.record;
  return numbers_per_row(sig);
}

/// Why `name` cannot name results (results/<name>/, <name>-seed<N>.h5, a summary.csv cell), or
/// "": letters, digits, '_', '.', '-' and '/' between non-empty segments other than "." and "..".
std::string config_name_problem(const std::string& name) {
  const std::string rule =
      "expected a config name of letters, digits, _ . - and / (no leading /, no empty, . or .. "
      "segment), got \"" + name + "\"";
  if (name.size() > 200) return "expected a config name of at most 200 characters";
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-' || c == '/'))
      return rule;
  std::size_t start = 0;
  while (true) {
    const std::size_t slash = name.find('/', start);
    const std::string segment = name.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
    if (segment.empty() || segment == "." || segment == "..") return rule;
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  return {};
}

experiment::RunSpec read_run(const Node& root, const std::string& source, const LoadOptions& options) {
  const MapField m(Field{&root, ""}, {"name", "description", "seed", "defaults", "stages"});
  experiment::RunSpec spec;
  spec.source = source;
  spec.name = std::filesystem::path(source).stem().string();
  if (spec.name.empty()) spec.name = "config";
  if (auto v = m.get("name")) {
    spec.name = read_name(*v);
    if (const std::string why = config_name_problem(spec.name); !why.empty()) v->fail(why);
  } else if (const std::string why = config_name_problem(spec.name); !why.empty()) {
    throw InputError(source + ": the config name comes from the file name: " + why +
                     "; give the config a `name:`");
  }
  if (auto v = m.get("description")) read_string(*v);
  if (auto v = m.get("seed"))
    spec.seed = static_cast<std::uint64_t>(read_integer(*v, 0, INT64_MAX));
  Node no_defaults;
  no_defaults.kind = Node::Kind::kMap;
  const Node* defaults = &no_defaults;
  if (auto v = m.get("defaults")) {
    if (!v->node->is_map()) v->fail("expected a mapping of stage keys, got " + v->node->describe());
    defaults = v->node;
  }
  const Field stages = m.need("stages");
  double recorded = 0.0;
  for (const Field& item : read_list(stages, true)) {
    const Node merged = merge(*defaults, *item.node);
    const std::size_t index = spec.stages.size();
    StageSpec& stage = spec.stages.emplace_back();
    const double per_row = read_stage(Field{&merged, item.path}, index, options, &stage);
    recorded += per_row * static_cast<double>(stage.record.rows(stage.steps() * stage.episodes));
  }
  if (!(recorded <= kMaxRecordedNumbers))
    stages.fail("the run records " + fmt::format("{:.3g}", recorded) +
                " numbers (sum over stages of recorded steps x (2n + p + 2m + 2)), more than the "
                "limit of 2e9; record fewer steps (record: summary or {type: decimated, every: N})");
  return spec;
}

}  // namespace

experiment::RecordSpec parse_record_option(const std::string& text) {
  experiment::RecordSpec r;
  const auto bad = [&]() {
    return InputError("--record: expected full, summary or decimated:N with an integer N from 1 "
                      "to 1e8, got \"" + text + "\"");
  };
  if (text == "full") return r;
  if (text == "summary") {
    r.level = experiment::RecordLevel::kSummary;
    return r;
  }
  const std::string prefix = "decimated:";
  if (text.compare(0, prefix.size(), prefix) != 0) throw bad();
  const std::string digits = text.substr(prefix.size());
  if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos)
    throw bad();
  r.every = std::stoll(digits);
  if (r.every < 1 || r.every > 100000000) throw bad();
  r.level = experiment::RecordLevel::kDecimated;
  return r;
}

experiment::RunSpec load_string(const std::string& yaml, const std::string& source_name,
                                const std::vector<std::string>& overrides,
                                const LoadOptions& options) {
  if (yaml.size() > kMaxConfigBytes)
    throw InputError(source_name + ": config larger than the limit of 1 MiB (1048576 bytes)");
  Node root = parse_document(yaml, source_name);
  for (const auto& o : overrides) apply_override(root, o);
  experiment::RunSpec spec = read_run(root, source_name, options);
  spec.resolved_yaml = to_yaml(spec);
  return spec;
}

experiment::RunSpec load_file(const std::string& path, const std::vector<std::string>& overrides,
                              const LoadOptions& options) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw InputError(path + ": cannot open config file: " + std::strerror(EISDIR));
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (file == nullptr)
    throw InputError(path + ": cannot open config file: " + std::strerror(errno));
  // At most the limit plus one byte is read: /dev/zero or a huge file is refused at once.
  std::string text;
  char buffer[1 << 16];
  std::size_t got = 0;
  while (text.size() <= kMaxConfigBytes &&
         (got = std::fread(buffer, 1, std::min(sizeof buffer, kMaxConfigBytes + 1 - text.size()), file)) > 0)
    text.append(buffer, got);
  const bool failed = std::ferror(file) != 0;
  const int err = errno;
  std::fclose(file);
  if (failed) throw InputError(path + ": cannot read config file: " + std::strerror(err));
  if (text.size() > kMaxConfigBytes)
    throw InputError(path + ": config file larger than the limit of 1 MiB (1048576 bytes)");
  return load_string(text, path, overrides, options);
}

}  // namespace scl::config
