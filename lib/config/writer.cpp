// to_yaml: the resolved RunSpec in the schema of docs/config-reference.md.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <variant>

#include "config/fields.hpp"
#include "config/loader.hpp"

namespace scl::config {
namespace {

std::string num(double v) {
  if (std::isnan(v)) return ".nan";  // loads back as an error, never as a silent value
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  return format_number(v);
}

/// A plain scalar when that reads back as the same string, else double-quoted.
std::string str(const std::string& s) {
  static const char* const kReserved[] = {"true", "false", "null", "yes", "no",
                                          "on",   "off",   "y",    "n",   "~"};
  bool plain = !s.empty() && (std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_');
  for (char c : s)
    plain = plain && (std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' ||
                      c == '-' || c == '/');
  std::string l;
  for (char c : s) l += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* r : kReserved) plain = plain && l != r;
  if (plain) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\x%02x", static_cast<unsigned>(c));
      out += esc;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string flow(const std::vector<double>& v) {
  std::string out;
  for (double x : v) out += (out.empty() ? "" : ", ") + num(x);
  return "[" + out + "]";
}

std::string flow(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& x : v) out += (out.empty() ? "" : ", ") + str(x);
  return "[" + out + "]";
}

std::string flow(const Eigen::MatrixXd& M) {
  std::string out;
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    std::vector<double> row;
    for (Eigen::Index j = 0; j < M.cols(); ++j) row.push_back(M(i, j));
    out += (i == 0 ? "" : ", ") + flow(row);
  }
  return "[" + out + "]";
}

std::string yes_no(bool b) { return b ? "true" : "false"; }

std::string carry(const experiment::CarrySpec& c) {
  std::string out = "{enabled: " + yes_no(c.enabled) + ", margin: " + num(c.margin) +
                    ", new_radius: " + num(c.new_radius) + ", bounds: [";
  for (std::size_t i = 0; i < c.bounds.size(); ++i) {
    const auto& b = c.bounds[i];
    out += (i > 0 ? ", " : "") + std::string("{rows: ") + flow(b.rows) + ", cols: " + flow(b.cols) +
           ", range: " + flow(std::vector{b.lower, b.upper}) + "}";
  }
  return out + "]}";
}
std::string kernel(experiment::NewEntries e) {
  return e == experiment::NewEntries::kIdentity ? "identity" : "zero";
}

/// Appends "key: value" lines at one indentation.
class Block {
 public:
  Block(std::string* out, int indent) : out_(out), indent_(indent) {}
  Block& add(const std::string& key, const std::string& value) {
    *out_ += std::string(static_cast<std::size_t>(indent_), ' ') + key + ":" +
             (value.empty() ? "" : " " + value) + "\n";
    return *this;
  }
  /// "key:" followed by a nested block.
  Block nested(const std::string& key) {
    add(key, "");
    return Block(out_, indent_ + 2);
  }
  /// "key: []" when `count` is 0, else "key:" followed by a nested block for the items.
  Block list(const std::string& key, std::size_t count) {
    add(key, count == 0 ? "[]" : "");
    return Block(out_, indent_ + 2);
  }
  /// "- " list item lines of flow text.
  Block& item(const std::string& text) {
    *out_ += std::string(static_cast<std::size_t>(indent_), ' ') + "- " + text + "\n";
    return *this;
  }

 private:
  std::string* out_;
  int indent_;
};

void write_plant(Block b, const experiment::PlantSpec& plant) {
  if (const auto* msd = std::get_if<plant::MsdParams>(&plant)) {
    b.add("type", "mass_spring_damper");
    Block masses = b.nested("masses");
    for (const auto& m : msd->masses)
      masses.item("{name: " + str(m.name) + ", m: " + num(m.m) + ", k: " + num(m.k) +
                  ", c: " + num(m.c) + "}");
  } else if (const auto* lti = std::get_if<plant::LtiParams>(&plant)) {
    const auto names = [](std::vector<std::string> v, const char* prefix, Eigen::Index count) {
      if (v.empty())
        for (Eigen::Index i = 0; i < count; ++i) v.push_back(prefix + std::to_string(i));
      return v;
    };
    b.add("type", "lti")
        .add("A", flow(lti->A))
        .add("B", flow(lti->B))
        .add("discrete", yes_no(lti->discrete))
        .add("states", flow(names(lti->state_names, "x", lti->A.rows())))
        .add("inputs", flow(names(lti->input_names, "u", lti->B.cols())));
  } else {
    const auto& q = std::get<experiment::QuadrotorSpec>(plant);
    const plant::QuadrotorParams& p = q.params;
    b.add("type", "quadrotor")
        .add("reduced", yes_no(p.reduced))
        .add("rotor_inputs", yes_no(q.rotor_inputs))
        .add("Ixx", num(p.Ixx))
        .add("Iyy", num(p.Iyy))
        .add("Izz", num(p.Izz))
        .add("mass", num(p.mass))
        .add("g", num(p.g))
        .add("arm_length", num(p.arm_length))
        .add("arm_angle_deg", num(p.arm_angle_deg))
        .add("b", num(p.b))
        .add("d", num(p.d));
  }
}

std::string excitation_flow(const signal::ExcitationParams& e) {
  if (std::holds_alternative<signal::NoExcitation>(e)) return "{type: none}";
  if (const auto* g = std::get_if<signal::GaussianExcitation>(&e))
    return "{type: gaussian, mean: " + flow(g->mean) + ", std: " + flow(g->std) + "}";
  const auto& m = std::get<signal::MultisineExcitation>(e);
  return "{type: multisine, amplitude: " + flow(m.amplitude) + ", f_lo: " + num(m.f_lo) +
         ", f_hi: " + num(m.f_hi) + ", tones: " + std::to_string(m.tones) + "}";
}

std::string supervisor_flow(const experiment::SupervisorSpec& s) {
  if (const auto* lqr = std::get_if<experiment::LqrSupervisor>(&s))
    return "{type: lqr, Q: " + flow(lqr->Q) + ", R: " + flow(lqr->R) + "}";
  if (const auto* g = std::get_if<experiment::GainSupervisor>(&s))
    return "{type: gains, K: " + flow(g->K) + "}";
  return "{type: none}";
}

std::string initial_policy_flow(const experiment::InitialPolicySpec& p) {
  if (const auto* g = std::get_if<experiment::InitialGain>(&p))
    return "{type: gain, inputs: " + flow(g->inputs) + ", states: " + flow(g->states) + ", K: " + flow(g->K) + "}";
  if (const auto* k = std::get_if<experiment::InitialKernel>(&p))
    return "{type: kernel, signals: " + flow(k->signals) + ", H: " + flow(k->H) + "}";
  if (const auto* m = std::get_if<experiment::PriorModelPolicy>(&p))
    return "{type: prior_model, A: " + flow(m->A) + ", B: " + flow(m->B) + ", discrete: " + yes_no(m->discrete) + "}";
  return "{type: none}";
}

void write_stage(Block b, const experiment::StageSpec& s) {
  b.add("name", str(s.name))
      .add("dt", num(s.dt))
      .add("duration", num(s.duration))
      .add("episodes", std::to_string(s.episodes))
      .add("rmse_after", num(s.rmse_after))
      .add("divergence_limit", num(s.divergence_limit));
  write_plant(b.nested("plant"), s.plant);

  Block ref = b.list("reference", s.reference.sinusoids.size());
  for (const auto& r : s.reference.sinusoids) {
    const std::string phase =
        r.phase_lo == r.phase_hi ? num(r.phase_lo) : flow(std::vector{r.phase_lo, r.phase_hi});
    ref.item("{name: " + str(r.name) + ", amplitude: " + num(r.amplitude) +
             ", frequency: " + num(r.omega) + ", unit: rad/s, phase: " + phase + "}");
  }

  b.nested("agent")
      .add("inputs", flow(s.task.agent_inputs))
      .add("algorithm", s.learner.algorithm == agent::Algorithm::kValueIteration    ? "vi"
                        : s.learner.algorithm == agent::Algorithm::kPolicyIteration ? "pi"
                                                                                    : "model_based")
      .add("discount", num(s.task.discount))
      .add("sample_factor", num(s.learner.sample_factor))
      .add("max_condition", num(s.learner.max_condition))
      .add("constant_feature", yes_no(s.learner.constant_feature))
      .add("estimator", s.learner.estimator == agent::Estimator::kAllData ? "all_data" : "epoch")
      .add("instrument", s.learner.instrument == agent::Instrument::kLagged       ? "lagged"
                          : s.learner.instrument == agent::Instrument::kLagged2sls ? "lagged_2sls"
                                                                                   : "none")
      .add("forgetting", num(s.learner.forgetting))
      .add("sweeps", s.learner.sweeps == 0 ? std::string("auto") : std::to_string(s.learner.sweeps))
      .add("sweep_tolerance", num(s.learner.sweep_tolerance))
      .add("update_every", std::to_string(s.learner.update_every))
      .add("learning", yes_no(s.learner.learning))
      .add("initial_kernel", kernel(s.initial_kernel))
      .add("initial_policy", initial_policy_flow(s.initial_policy));

  Block task = b.nested("task");
  Block errors = task.nested("errors");
  for (const auto& e : s.task.errors)
    errors.item("{state: " + str(e.state) +
                (e.reference.empty() ? "" : ", reference: " + str(e.reference)) +
                ", weight: " + num(e.weight) + "}");
  task.add("input_weight", flow(s.task.input_weight));

  b.add("excitation", excitation_flow(s.excitation))
      .add("noise", "{mean: " + flow(s.noise.mean) + ", std: " + flow(s.noise.std) + "}")
      .add("bounds",
           s.bounds.lower.empty() && s.bounds.upper.empty()
               ? "{}"
               : "{lower: " + flow(s.bounds.lower) + ", upper: " + flow(s.bounds.upper) + "}");

  Block init = b.list("initial_state", s.initial_state.size());
  for (const auto& r : s.initial_state)
    init.item("{states: " + flow(r.states) + ", range: " + flow(std::vector{r.lower, r.upper}) +
              "}");

  b.add("supervisor", supervisor_flow(s.supervisor));

  Block fatal = b.list("fatal_bounds", s.fatal_bounds.size());
  for (const auto& f : s.fatal_bounds)
    fatal.item("{state: " + str(f.state) + ", range: " + flow(std::vector{f.lower, f.upper}) + "}");

  static const char* kHolds[] = {"none", "new_inputs", "policy"};
  b.add("transfer",
        "{enabled: " + yes_no(s.transfer.enabled) +
            ", new_entries: " + kernel(s.transfer.new_entries) +
            ", new_inputs_from_supervisor: " + yes_no(s.transfer.new_inputs_from_supervisor) +
            ", map_rotor_speeds: " + yes_no(s.transfer.map_rotor_speeds) +
            ", hold: " + kHolds[static_cast<int>(s.transfer.hold)] + "}");

  const auto& o = s.sysid.options;
  static const char* kWindows[] = {"growing", "sliding", "forgetting"};
  // The estimator is written only when it is not the default, so that the resolved configs
  // (and the result digests) of least-squares runs stay as they were.
  const std::string estimator =
      o.estimator == sysid::Estimator::kInstrumental ? ", estimator: instrumental" : "";
  b.add("sysid", "{enabled: " + yes_no(s.sysid.enabled) + estimator + ", window: " + kWindows[static_cast<int>(o.window)] +
                     ", window_length: " + std::to_string(o.window_length) + ", forgetting: " + num(o.forgetting) +
                     ", sample_factor: " + num(o.sample_factor) + ", bound: " +
                     (o.bound == sysid::BoundType::kUniform ? "uniform" : "normal") + ", lambda: " + num(o.lambda) +
                     ", record_every: " + std::to_string(s.sysid.record_every) +
                     ", update_every: " + std::to_string(o.update_every) + ", carry: " + carry(s.sysid.carry) + "}");
  if (const auto* sh = std::get_if<experiment::SherpaSpec>(&s.safety)) {
    static const char* kLast[] = {"backup_gain", "zero", "pass_through", "model_gain", "held_policy"};
    Block safety = b.nested("safety");
    safety.add("type", "sherpa")
        .add("restricted", flow(sh->restricted))
        .add("sensor_reach", flow(sh->sensor_reach));
    Block close = safety.list("closeness", sh->closeness.size());
    for (const auto& c : sh->closeness) close.item("{states: " + flow(c.states) + ", delta: " + num(c.delta) + "}");
    safety.add("horizon", "[" + std::to_string(sh->h_min) + ", " + std::to_string(sh->h_max) + "]")
        .add("backup_tries", std::to_string(sh->backup_tries))
        .add("action_tries", std::to_string(sh->action_tries))
        .add("max_backups", std::to_string(sh->max_backups))
        .add("perturbation", num(sh->perturbation))
        .add("random_probability", num(sh->random_probability))
        .add("keep_excitation", yes_no(sh->keep_excitation))
        .add("excitation_sigmas", num(sh->excitation_sigmas))
        .add("noise_in_initial", yes_no(sh->noise_in_initial))
        .add("noise_sigmas", num(sh->noise_sigmas))
        .add("include_supervisor", yes_no(sh->include_supervisor))
        .add("model_backup", yes_no(sh->model_backup))
        .add("model_backup_every", std::to_string(sh->model_backup_every))
        .add("last_resort", kLast[static_cast<int>(sh->last_resort)])
        .add("excite_last_resort", yes_no(sh->excite_last_resort))
        .add("last_resort_search_every", std::to_string(sh->last_resort_search_every))
        .add("sets", sh->sets == experiment::SetsSpec::kZonotope ? "zonotope" : "interval")
        .add("zonotope_order", std::to_string(sh->zonotope_order))
        .add("closeness_search",
             sh->closeness_search == experiment::ClosenessSearchSpec::kNeighbours ? "neighbours" : "cell");
  } else {
    b.add("safety", "{type: none}");
  }
  // Full is the default and is left out, so full-level results keep the config text (and
  // config_sha256) they had before record levels existed.
  if (s.record.level == experiment::RecordLevel::kSummary) b.add("record", "summary");
  if (s.record.level == experiment::RecordLevel::kDecimated)
    b.add("record", "{type: decimated, every: " + std::to_string(s.record.every) + "}");
}

}  // namespace

std::string to_yaml(const experiment::RunSpec& spec) {
  std::string out;
  Block top(&out, 0);
  top.add("name", str(spec.name)).add("seed", std::to_string(spec.seed));
  top.list("stages", spec.stages.size());
  for (const auto& s : spec.stages) {
    // "- " then the stage's keys indented under it.
    std::string stage;
    write_stage(Block(&stage, 4), s);
    stage.replace(0, 4, "  - ");
    out += stage;
  }
  return out;
}

}  // namespace scl::config
