#include "experiment/stage_runner.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "agent/lqt_task.hpp"
#include "agent/q_learner.hpp"
#include "common/glob.hpp"
#include "common/rng.hpp"
#include "curriculum/kernel_transfer.hpp"
#include "safety/sherpa.hpp"
#include "sysid/least_squares_identifier.hpp"
#include "signal/excitation.hpp"
#include "signal/reference.hpp"

namespace scl::experiment {

namespace {

// Coverage counts a true parameter as inside its bound up to rounding: noise-free data give
// bounds at rounding level, where the literal comparison is a coin toss.
constexpr double kCoverageTolerance = 1e-9;

template <class... Ts>
struct Overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;


struct InitialSampler {
  Eigen::VectorXd lower, upper;
  void sample(Rng& rng, Eigen::Ref<Eigen::VectorXd> x) const {
    for (Eigen::Index i = 0; i < x.size(); ++i)
      x(i) = upper(i) > lower(i) ? rng.uniform(lower(i), upper(i)) : lower(i);
  }
};

InitialSampler make_sampler(const std::vector<InitialRange>& ranges,
                            const std::vector<std::string>& names) {
  const auto n = static_cast<Eigen::Index>(names.size());
  InitialSampler s{Eigen::VectorXd::Zero(n), Eigen::VectorXd::Zero(n)};
  for (const auto& range : ranges)
    for (const auto& pattern : range.states)
      for (Eigen::Index i = 0; i < n; ++i)
        if (glob_match(pattern.c_str(), names[static_cast<std::size_t>(i)].c_str())) {
          s.lower(i) = range.lower;
          s.upper(i) = range.upper;
        }
  return s;
}

std::vector<int> expand(const std::vector<std::string>& patterns, const std::vector<std::string>& names) {
  std::vector<int> out;
  for (std::size_t i = 0; i < names.size(); ++i)
    for (const auto& pat : patterns)
      if (glob_match(pat.c_str(), names[i].c_str())) {
        out.push_back(static_cast<int>(i));
        break;
      }
  return out;
}

safety::SherpaParams sherpa_params(const SherpaSpec& sh, const StageSpec& spec, const agent::LqtTask& task,
                                   const signal::Saturation& sat, const Eigen::VectorXd& noise_mean,
                                   const Eigen::VectorXd& noise_std) {
  safety::SherpaParams p;
  const Eigen::Index nx = task.n + task.p;
  const Eigen::VectorXd reach = signal::broadcast(sh.sensor_reach, static_cast<Eigen::Index>(sh.restricted.size()), "safety.sensor_reach");
  p.fss_lower.resize(static_cast<Eigen::Index>(sh.restricted.size()));
  p.fss_upper.resizeLike(p.fss_lower);
  for (std::size_t i = 0; i < sh.restricted.size(); ++i) {
    p.restricted.push_back(plant::index_of(task.X_names, sh.restricted[i]));
    for (const auto& b : spec.fatal_bounds)
      if (b.state == sh.restricted[i]) {
        p.fss_lower(static_cast<Eigen::Index>(i)) = b.lower;
        p.fss_upper(static_cast<Eigen::Index>(i)) = b.upper;
      }
  }
  p.reach = reach;
  std::vector<double> delta;
  for (const auto& c : sh.closeness)
    for (int idx : expand(c.states, task.X_names))
      if (std::find(p.closeness.begin(), p.closeness.end(), idx) == p.closeness.end()) {
        p.closeness.push_back(idx);
        delta.push_back(c.delta);
      }
  p.delta = Eigen::Map<const Eigen::VectorXd>(delta.data(), static_cast<Eigen::Index>(delta.size()));
  p.h_min = sh.h_min;
  p.h_max = sh.h_max;
  p.backup_tries = sh.backup_tries;
  p.action_tries = sh.action_tries;
  p.max_backups = sh.max_backups;
  p.perturbation = sh.perturbation;
  p.random_probability = sh.random_probability;
  p.keep_excitation = sh.keep_excitation;
  p.excitation_mean = Eigen::VectorXd::Zero(task.m);
  p.excitation_radius = Eigen::VectorXd::Zero(task.m);
  if (const auto* g = std::get_if<signal::GaussianExcitation>(&spec.excitation)) {
    p.excitation_mean = signal::broadcast(g->mean, task.m, "excitation.mean");
    p.excitation_radius = sh.excitation_sigmas * signal::broadcast(g->std, task.m, "excitation.std");
  } else if (const auto* ms = std::get_if<signal::MultisineExcitation>(&spec.excitation)) {
    // A hard bound: `tones` tones of amplitude a/sqrt(tones) each.
    p.excitation_radius = std::sqrt(static_cast<double>(ms->tones)) *
                          signal::broadcast(ms->amplitude, task.m, "excitation.amplitude");
  }
  p.noise_in_initial = sh.noise_in_initial;
  p.noise_radius = Eigen::VectorXd::Zero(nx);
  p.noise_radius.head(task.n) = noise_mean.cwiseAbs() + sh.noise_sigmas * noise_std;
  p.include_supervisor = sh.include_supervisor;
  p.last_resort = static_cast<safety::LastResort>(static_cast<int>(sh.last_resort));
  p.excite_last_resort = sh.excite_last_resort;
  p.search_every = sh.last_resort_search_every;
  p.model_backup = sh.model_backup;
  p.u_lower = sat.lower;
  p.u_upper = sat.upper;
  p.agent_rows = task.agent_inputs;
  return p;
}

}  // namespace

Eigen::MatrixXd supervisor_gain(const SupervisorSpec& spec, const agent::LqtTask& task,
                                std::string* note) {
  const auto ms = static_cast<Eigen::Index>(task.supervisor_inputs.size());
  Eigen::MatrixXd Ks = Eigen::MatrixXd::Zero(ms, task.n + task.p);
  if (ms == 0) return Ks;
  std::visit(Overloaded{
                 [&](const NoSupervisor&) {},
                 [&](const LqrSupervisor& s) {
                   const Eigen::MatrixXd Q = signal::broadcast(s.Q, task.n, "supervisor.Q").asDiagonal();
                   const Eigen::MatrixXd R = signal::broadcast(s.R, task.m, "supervisor.R").asDiagonal();
                   const auto res = agent::supervisor_lqr(task, Q, R, &Ks);
                   if (!res.ok()) *note += "supervisor LQR failed: " + res.message + "; ";
                 },
                 [&](const GainSupervisor& s) {
                   if (s.K.rows() != ms || s.K.cols() != task.n + task.p)
                     throw std::invalid_argument("supervisor gains have the wrong shape");
                   Ks = s.K;
                 },
             },
             spec);
  return Ks;
}

Eigen::MatrixXd transferred_kernel(const TransferSpec& spec, const Carry& previous,
                                   const std::vector<std::string>& kernel_names,
                                   const std::vector<std::string>& agent_input_names,
                                   StageRecord* rec) {
  Eigen::MatrixXd H_prev = previous.H;
  std::vector<std::string> prev_names = previous.kernel_names;
  std::string note;
  if (spec.map_rotor_speeds) {
    const auto* quad = previous.plant ? std::get_if<QuadrotorSpec>(previous.plant) : nullptr;
    if (quad == nullptr || quad->rotor_inputs)
      throw std::invalid_argument("transfer.map_rotor_speeds needs a force/torque quadrotor stage before it");
    const Eigen::Matrix4d xi = plant::rotor_mapping(quad->params);
    const char* forces[4] = {"f_t", "tau_x", "tau_y", "tau_z"};
    const auto d = static_cast<Eigen::Index>(prev_names.size());
    Eigen::MatrixXd S = Eigen::MatrixXd::Identity(d, d);  // [X; u] = S [X; Ω]
    std::vector<int> cols;
    for (const char* f : forces) cols.push_back(plant::index_of(prev_names, f));
    for (int c : cols)
      if (c < 0) throw std::invalid_argument("transfer.map_rotor_speeds: the previous agent must drive f_t, tau_x, tau_y, tau_z");
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) S(cols[static_cast<std::size_t>(a)], cols[static_cast<std::size_t>(b)]) = xi(a, b);
    H_prev = S.transpose() * H_prev * S;
    for (int a = 0; a < 4; ++a) prev_names[static_cast<std::size_t>(cols[static_cast<std::size_t>(a)])] = "Omega" + std::to_string(a + 1);
    note += "kernel mapped to rotor speeds (H_Omega = S'HS, K_Omega = xi^-1 K); ";
  }
  auto tr = curriculum::transfer_kernel(H_prev, prev_names, kernel_names,
                                        spec.new_entries == NewEntries::kIdentity);
  rec->transfer_source = tr.source_index;
  Eigen::MatrixXd H = tr.H;
  int seeded = 0;
  if (spec.new_inputs_from_supervisor) {
    // A new agent input j that the supervisor drove starts as the Q-function of the
    // supervisor's row: q(X, u) = q_prev(X) + (u_j + k_s X)ᵀ h (u_j + k_s X) with h = H_jj, i.e.
    // H_{u_j,X} = h k_s and H_XX += h k_sᵀ k_s. Then K starts with the supervisor's row and H
    // stays positive semidefinite if the carried kernel was.
    for (std::size_t z = 0; z < kernel_names.size(); ++z) {
      if (tr.source_index[z] >= 0) continue;
      const int sup_row = plant::index_of(previous.supervisor_input_names, kernel_names[z]);
      const bool agent_input = plant::index_of(agent_input_names, kernel_names[z]) >= 0;
      if (sup_row < 0 || !agent_input) continue;
      const auto zi = static_cast<Eigen::Index>(z);
      Eigen::VectorXd k = Eigen::VectorXd::Zero(H.rows());  // k_s on this stage's X columns
      for (std::size_t c = 0; c < previous.X_names.size(); ++c) {
        const int col = plant::index_of(kernel_names, previous.X_names[c]);
        if (col >= 0) k(col) = previous.supervisor_K(sup_row, static_cast<Eigen::Index>(c));
      }
      const double h = H(zi, zi);
      H += h * k * k.transpose();
      H.row(zi) += h * k.transpose();
      H.col(zi) += h * k;
      H(zi, zi) = h;  // k(zi) = 0, so the two lines above only touched the off-diagonal
      rec->transfer_source[z] = -2;
      ++seeded;
    }
  }
  note += fmt::format("kernel transfer copied {} entries ({} signals carried, {} new, {} dropped)",
                      tr.copied_entries, tr.carried.size(), tr.added.size(), tr.dropped.size());
  if (seeded > 0) note += fmt::format("; {} new agent inputs start from the supervisor's gain", seeded);
  rec->transfer_note = note;
  return H;
}

double gain_error(const Eigen::MatrixXd& K, const Eigen::MatrixXd& K_star) {
  if (K_star.size() == 0 || K.rows() != K_star.rows() || K.cols() != K_star.cols())
    return std::numeric_limits<double>::infinity();
  const double ref = K_star.norm();
  return ref > 0.0 ? (K - K_star).norm() / ref : (K - K_star).norm();
}

plant::LtiModel build_plant(const PlantSpec& spec, double dt) {
  const plant::LtiModel model = std::visit(
      Overloaded{
          [](const plant::LtiParams& p) { return plant::make_lti(p); },
          [](const plant::MsdParams& p) { return plant::mass_spring_damper(p); },
          [](const QuadrotorSpec& q) {
            return q.rotor_inputs ? plant::quadrotor_rotor_input(q.params) : plant::quadrotor(q.params);
          },
      },
      spec);
  return plant::discretise(model, dt);
}

StageRecord run_stage(const StageSpec& spec, const StageContext& ctx) {
  const auto wall_start = std::chrono::steady_clock::now();
  StageRecord rec;
  rec.name = spec.name;
  rec.dt = spec.dt;
  rec.seed = ctx.seed;

  const plant::LtiModel model = build_plant(spec.plant, spec.dt);
  const signal::Reference reference(spec.reference, spec.dt);
  const agent::LqtTask task = agent::make_lqt_task(model, reference, spec.task);
  const Eigen::Index n = task.n, p = task.p, m = task.m, ma = task.m_a(), nx = n + p;

  rec.state_names = model.state_names;
  rec.input_names = model.input_names;
  rec.reference_names = reference.names();
  for (int i : task.agent_inputs) rec.agent_input_names.push_back(model.input_names[i]);
  for (int i : task.supervisor_inputs) rec.supervisor_input_names.push_back(model.input_names[i]);
  rec.kernel_names = task.Z_names();
  std::vector<Eigen::Index> tracking_rows;
  for (std::size_t e = 0; e < spec.task.errors.size(); ++e)
    if (!spec.task.errors[e].reference.empty()) {
      tracking_rows.push_back(static_cast<Eigen::Index>(e));
      rec.tracking_names.push_back(spec.task.errors[e].state + "-" + spec.task.errors[e].reference);
    }

  std::string& note = rec.metrics.note;
  rec.supervisor_K = supervisor_gain(spec.supervisor, task, &note);
  const agent::Optimum optimum = agent::lqt_optimum(task, rec.supervisor_K);
  rec.metrics.optimum_ok = optimum.ok();
  if (optimum.ok()) {
    rec.optimum_H = optimum.H;
    rec.optimum_K = optimum.K;
  } else {
    note += "no optimum for the true model: " + optimum.dare.message + "; ";
  }

  // Initial kernel: transferred by signal name, or H0.
  const bool identity = spec.initial_kernel == NewEntries::kIdentity;
  Eigen::MatrixXd H0 = Eigen::MatrixXd::Zero(nx + ma, nx + ma);
  if (identity) H0.setIdentity();
  if (ctx.previous != nullptr && spec.transfer.enabled) {
    H0 = transferred_kernel(spec.transfer, *ctx.previous, rec.kernel_names, rec.agent_input_names, &rec);
    if (ctx.log) ctx.log->info("stage {}: {}", ctx.stage_index, rec.transfer_note);
  }
  rec.initial_H = H0;
  agent::QLearner learner(spec.learner, nx, ma, task.gamma, H0);

  // Streams, each derived from (seed, stage, component).
  const std::uint64_t seed = ctx.seed;
  const int si = ctx.stage_index;
  Rng init_rng(stream_seed(seed, si, Stream::kInitialState));
  Rng phase_rng(stream_seed(seed, si, Stream::kReferencePhase));
  const bool learning = spec.learner.learning;
  auto excitation = signal::make_excitation(
      learning ? spec.excitation : signal::ExcitationParams{signal::NoExcitation{}}, m, spec.dt,
      stream_seed(seed, si, Stream::kExcitation));
  const Eigen::VectorXd noise_mean = signal::broadcast(spec.noise.mean, n, "noise.mean");
  const Eigen::VectorXd noise_std = signal::broadcast(spec.noise.std, n, "noise.std");
  signal::MeasurementNoise noise(noise_mean, noise_std, stream_seed(seed, si, Stream::kMeasurementNoise));
  signal::Saturation sat;
  const double inf = std::numeric_limits<double>::infinity();
  sat.lower = spec.bounds.lower.empty() ? Eigen::VectorXd::Constant(m, -inf)
                                        : signal::broadcast(spec.bounds.lower, m, "bounds.lower");
  sat.upper = spec.bounds.upper.empty() ? Eigen::VectorXd::Constant(m, inf)
                                        : signal::broadcast(spec.bounds.upper, m, "bounds.upper");
  const InitialSampler sampler = make_sampler(spec.initial_state, model.state_names);

  std::vector<std::pair<int, std::pair<double, double>>> fss;
  for (const auto& fb : spec.fatal_bounds)
    fss.push_back({plant::index_of(model.state_names, fb.state), {fb.lower, fb.upper}});

  // Identification and the safety filter (SPEC §5–6).
  const auto* sherpa_spec = std::get_if<SherpaSpec>(&spec.safety);
  std::unique_ptr<sysid::LeastSquaresIdentifier> ident;
  if (sherpa_spec != nullptr || spec.sysid.enabled)
    ident = std::make_unique<sysid::LeastSquaresIdentifier>(spec.sysid.options, n, m, p);
  std::unique_ptr<safety::SafetyFilter> filter;
  if (sherpa_spec != nullptr) {
    const auto params = sherpa_params(*sherpa_spec, spec, task, sat, noise_mean, noise_std);
    for (int r : params.restricted) rec.restricted_names.push_back(task.X_names[static_cast<std::size_t>(r)]);
    filter = std::make_unique<safety::Sherpa>(params, stream_seed(seed, si, Stream::kSafety));
  } else {
    filter = std::make_unique<safety::PassThrough>();
  }
  auto* sherpa = dynamic_cast<safety::Sherpa*>(filter.get());
  // Model-based backup candidate (SherpaSpec::model_backup): the certainty-equivalent LQT gain
  // of the identified midpoint model, same Q, R, γ and supervisor rows as the agent's task.
  agent::LqtTask task_est = task;
  std::int64_t last_model_gain_step = -1, seen_updates = 0;
  interval::IntervalModel imodel{Eigen::MatrixXd::Zero(nx, nx), Eigen::MatrixXd::Zero(nx, nx),
                                 Eigen::MatrixXd::Zero(nx, m), Eigen::MatrixXd::Zero(nx, m)};
  const Eigen::MatrixXd A_true = model.A, B_true = model.B, F_true = reference.F();
  if (ident) {
    for (const char* mat : {"A", "B", "F"}) {
      const Eigen::Index rows = mat[0] == 'F' ? p : n;
      const Eigen::Index cols = mat[0] == 'A' ? n : (mat[0] == 'B' ? m : p);
      for (Eigen::Index i = 0; i < rows; ++i)
        for (Eigen::Index j = 0; j < cols; ++j)
          rec.sysid_names.push_back(fmt::format("{}[{},{}]", mat, i, j));
    }
  }

  const std::int64_t per_episode = spec.steps();
  const std::int64_t total = per_episode * spec.episodes;
  rec.t.resize(total);
  rec.episode.resize(total);
  rec.x.resize(total, n);
  rec.x_meas.resize(total, n);
  rec.r.resize(total, p);
  rec.u.resize(total, m);
  rec.u_agent.resize(total, m);
  rec.cost.resize(total);
  rec.safety_mode.assign(static_cast<std::size_t>(total), -1);
  const auto nr = static_cast<Eigen::Index>(rec.restricted_names.size());
  rec.sss_lower.resize(total, nr);
  rec.sss_upper.resize(total, nr);
  rec.backup_steps_left.assign(static_cast<std::size_t>(total), 0);
  rec.candidates_tried.assign(static_cast<std::size_t>(total), 0);
  rec.backup_index.assign(static_cast<std::size_t>(total), -1);
  rec.backup_source.assign(static_cast<std::size_t>(total), 0);
  const int record_every = std::max(1, spec.sysid.record_every);
  const auto nparams = static_cast<Eigen::Index>(rec.sysid_names.size());
  const std::int64_t sysid_capacity = ident ? total / record_every + 1 : 0;
  rec.sysid_estimate.resize(sysid_capacity, nparams);
  rec.sysid_bound.resize(sysid_capacity, nparams);
  rec.sysid_t.reserve(static_cast<std::size_t>(sysid_capacity));
  rec.sysid_coverage.reserve(static_cast<std::size_t>(sysid_capacity));
  // One entry per epoch that can end in this stage (an epoch ends every epoch_length()
  // observations, one per step), sized now: recording an update copies into it and does not
  // allocate. Trimmed to the attempted updates after the loop.
  const std::size_t update_capacity =
      learning ? static_cast<std::size_t>(learner.max_updates(total)) : 0;
  {
    KernelUpdate sized;
    sized.H.resize(nx + ma, nx + ma);
    sized.K.resize(ma, nx);
    rec.updates.assign(update_capacity, sized);
  }
  std::size_t update_count = 0;

  plant::Plant plant(model);
  // Workspace, sized once: the step loop below does not allocate.
  Eigen::VectorXd x0(n), y(nx), y_next(nx), r(p), r_next(p), u(m), e(m), u_a(ma), Ky(ma);
  Eigen::VectorXd Q1y(nx), Ru_a(ma);
  Eigen::VectorXd err(static_cast<Eigen::Index>(spec.task.errors.size()));
  Eigen::VectorXd sq_err = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(tracking_rows.size()));
  Eigen::MatrixXd K_full = agent::full_gain(task, learner.K(), rec.supervisor_K);
  const Eigen::MatrixXd& F = reference.F();
  const Eigen::MatrixXd& Q1 = task.Q1;
  const Eigen::MatrixXd& R = task.R;
  const auto& agent_in = task.agent_inputs;
  const auto& sup_in = task.supervisor_inputs;

  agent::ClosedLoopRadius radius_of(task);

  // After an attempted update, with K_full already the full gain of the kernel kept.
  auto record_update = [&](double t, const agent::UpdateOutcome& o) {
    if (update_count == rec.updates.size()) rec.updates.emplace_back();  // not reached: see above
    KernelUpdate& up = rec.updates[update_count++];
    up.t = t;
    up.status = static_cast<int>(o.status);
    up.condition = o.condition;
    up.rank = static_cast<int>(o.rank);
    up.H = learner.H();
    up.K = learner.K();
    up.gain_error = optimum.ok() ? gain_error(learner.K(), optimum.K) : std::numeric_limits<double>::quiet_NaN();
    up.closed_loop_radius = radius_of(K_full);
    if (o.updated()) {
      ++rec.metrics.updates_accepted;
    } else {
      ++rec.metrics.updates_rejected;
      if (ctx.log)
        ctx.log->debug("stage {} t={:.2f}: epoch rejected: {} (condition {:.3g}); kernel kept",
                       ctx.stage_index, t, agent::to_string(o.status), o.condition);
    }
  };

  std::int64_t k = 0, rmse_steps = 0;
  bool stopped = false;
  bool certified = false;  // the filter has certified an action in this stage
  for (int ep = 0; ep < spec.episodes && !stopped; ++ep) {
    sampler.sample(init_rng, x0);
    plant.reset(x0);
    reference.initial_state(phase_rng, r);
    noise.apply(plant.state(), y.head(n));
    y.tail(p) = r;
    for (std::int64_t s = 0; s < per_episode; ++s, ++k) {
      if (ctx.stop != nullptr && ctx.stop->load(std::memory_order_relaxed)) {
        stopped = true;
        break;
      }
      // Agent and supervisor propose u = -K y + e on their rows.
      excitation->sample(e);
      learner.act(y, Ky);
      for (Eigen::Index i = 0; i < ma; ++i) u(agent_in[static_cast<std::size_t>(i)]) = Ky(i);
      for (std::size_t i = 0; i < sup_in.size(); ++i)
        u(sup_in[i]) = -rec.supervisor_K.row(static_cast<Eigen::Index>(i)).dot(y);
      u += e;
      rec.u_agent.row(k) = u.transpose();
      sat.apply(u);
      filter->observe(y);
      const safety::Decision decision = filter->filter(safety::StepInput{y, K_full, e}, u);
      rec.safety_mode[static_cast<std::size_t>(k)] = static_cast<std::int8_t>(decision.mode);
      rec.backup_steps_left[static_cast<std::size_t>(k)] = decision.backup_steps_left;
      rec.candidates_tried[static_cast<std::size_t>(k)] = decision.candidates_tried;
      rec.backup_index[static_cast<std::size_t>(k)] = decision.backup_index;
      rec.backup_source[static_cast<std::size_t>(k)] = static_cast<std::int8_t>(decision.backup_source);
      if (decision.intervened()) ++rec.metrics.interventions;
      if (sherpa != nullptr) {
        rec.sss_lower.row(k) = sherpa->safe_set().lower().transpose();
        rec.sss_upper.row(k) = sherpa->safe_set().upper().transpose();
      }
      for (Eigen::Index i = 0; i < ma; ++i) u_a(i) = u(agent_in[static_cast<std::size_t>(i)]);
      Q1y.noalias() = Q1 * y;
      Ru_a.noalias() = R * u_a;
      const double cost = y.dot(Q1y) + u_a.dot(Ru_a);

      rec.t(k) = static_cast<double>(s) * spec.dt;
      rec.episode(k) = ep;
      rec.x.row(k) = plant.state().transpose();
      rec.x_meas.row(k) = y.head(n).transpose();
      rec.r.row(k) = r.transpose();
      rec.u.row(k) = u.transpose();
      rec.cost(k) = cost;
      bool fatal = false;
      for (const auto& [idx, b] : fss) {
        const double v = plant.state()(idx);
        if (v <= b.first || v >= b.second) {
          fatal = true;
          break;
        }
      }
      certified = certified || decision.mode == safety::Mode::kApprove || decision.mode == safety::Mode::kSuggest;
      if (fatal) {
        ++rec.metrics.fss_entries;
        if (decision.mode == safety::Mode::kInactive) ++rec.metrics.fss_entries_unfiltered;
        if (certified) ++rec.metrics.fss_entries_certified;
      }
      err.noalias() = task.C1.leftCols(n) * plant.state();
      err.noalias() += task.C1.rightCols(p) * r;
      if (rec.t(k) >= spec.rmse_after - 1e-9 * spec.dt) {
        ++rmse_steps;
        for (std::size_t j = 0; j < tracking_rows.size(); ++j) {
          const double v = err(tracking_rows[j]);
          sq_err(static_cast<Eigen::Index>(j)) += v * v;
        }
      }

      plant.step(u);
      r_next.noalias() = F * r;
      r.swap(r_next);
      noise.apply(plant.state(), y_next.head(n));
      y_next.tail(p) = r;

      if (ident) {
        const bool valid = ident->observe(y.head(n), u, y_next.head(n), y.tail(p), y_next.tail(p));
        const sysid::UncertainModel& est = ident->model();
        if (valid && ident->updates() != seen_updates) {  // a new solve: hand the model on
          seen_updates = ident->updates();
          if (rec.metrics.first_model_time < 0)
            rec.metrics.first_model_time = static_cast<double>(s + 1) * spec.dt;
          imodel.Tc.topLeftCorner(n, n) = est.A;
          imodel.Tc.bottomRightCorner(p, p) = est.F;
          imodel.Tr.topLeftCorner(n, n) = est.dA;
          imodel.Tr.bottomRightCorner(p, p) = est.dF;
          imodel.Bc.topRows(n) = est.B;
          imodel.Br.topRows(n) = est.dB;
          filter->set_model(imodel);
          if (sherpa != nullptr && sherpa_spec->model_backup &&
              (last_model_gain_step < 0 || k - last_model_gain_step >= sherpa_spec->model_backup_every)) {
            last_model_gain_step = k;
            if (ctx.model_solve) ctx.model_solve(true);
            task_est.T = imodel.Tc;
            task_est.B1 = imodel.Bc;
            const agent::Optimum ce = agent::lqt_optimum(task_est, rec.supervisor_K);
            bool offered = false;
            if (ce.ok()) {
              const Eigen::MatrixXd K_ce = agent::full_gain(task_est, ce.K, rec.supervisor_K);
              if (K_ce.allFinite() && agent::closed_loop_radius(task_est, K_ce) < 1.0) {
                sherpa->set_model_gain(K_ce);
                offered = true;
              }
            }
            if (!offered) sherpa->clear_model_gain();
            if (ctx.model_solve) ctx.model_solve(false);
          }
        }
        if (k % record_every == 0 && rec.sysid_rows < sysid_capacity) {
          const std::int64_t row = rec.sysid_rows++;
          rec.sysid_t.push_back(static_cast<double>(s + 1) * spec.dt);
          if (valid) {
            Eigen::Index c = 0;
            for (const Eigen::MatrixXd* M : {&est.A, &est.B, &est.F})
              for (Eigen::Index i = 0; i < M->rows(); ++i)
                for (Eigen::Index j = 0; j < M->cols(); ++j) rec.sysid_estimate(row, c++) = (*M)(i, j);
            c = 0;
            for (const Eigen::MatrixXd* M : {&est.dA, &est.dB, &est.dF})
              for (Eigen::Index i = 0; i < M->rows(); ++i)
                for (Eigen::Index j = 0; j < M->cols(); ++j) rec.sysid_bound(row, c++) = (*M)(i, j);
            rec.sysid_coverage.push_back(sysid::coverage(est, A_true, B_true, F_true, kCoverageTolerance));
          } else {
            rec.sysid_estimate.row(row).setConstant(std::numeric_limits<double>::quiet_NaN());
            rec.sysid_bound.row(row).setConstant(std::numeric_limits<double>::quiet_NaN());
            rec.sysid_coverage.push_back(std::numeric_limits<double>::quiet_NaN());
          }
        }
      }

      const auto outcome = learner.observe(y, u_a, cost, y_next);
      if (outcome.attempted()) {
        if (outcome.updated()) agent::full_gain(task, learner.K(), rec.supervisor_K, K_full);
        record_update(static_cast<double>(s + 1) * spec.dt, outcome);
      }
      y.swap(y_next);

      if (!plant.state().allFinite() || plant.state().cwiseAbs().maxCoeff() > ctx.divergence_limit) {
        rec.metrics.diverged = true;
        note += "state diverged at t=" + std::to_string(static_cast<double>(s + 1) * spec.dt) +
                " s of episode " + std::to_string(ep) + "; stage ended early; ";
        ++k;
        stopped = true;
        break;
      }
      if (ctx.progress && (k + 1) % ctx.progress_every == 0) ctx.progress(k + 1, total);
    }
  }
  rec.steps = k;
  rec.updates.resize(update_count);

  // Metrics (SPEC §4, §9).
  StageMetrics& mt = rec.metrics;
  if (ident && ident->model().valid) mt.sysid_coverage = sysid::coverage(ident->model(), A_true, B_true, F_true, kCoverageTolerance);
  mt.closed_loop_radius = agent::closed_loop_radius(task, K_full);
  mt.stabilising = mt.closed_loop_radius < 1.0;
  mt.gain_error = optimum.ok() ? gain_error(learner.K(), optimum.K) : std::numeric_limits<double>::quiet_NaN();
  if (!tracking_rows.empty() && rmse_steps > 0) {
    mt.tracking_rmse_per_signal = (sq_err / static_cast<double>(rmse_steps)).cwiseSqrt();
    mt.tracking_rmse = std::sqrt(sq_err.sum() / static_cast<double>(rmse_steps * static_cast<std::int64_t>(tracking_rows.size())));
  } else {
    mt.tracking_rmse_per_signal = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(tracking_rows.size()));
    mt.tracking_rmse = std::numeric_limits<double>::quiet_NaN();
  }
  mt.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  rec.final_H = learner.H();
  rec.final_K = learner.K();
  return rec;
}

}  // namespace scl::experiment
