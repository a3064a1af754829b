#include "experiment/learning_agent.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

#include "common/rng.hpp"
#include "curriculum/kernel_transfer.hpp"
#include "linalg/eig.hpp"
#include "plant/quadrotor.hpp"

#include "common/overloaded.hpp"

namespace scl::experiment {

namespace {
Eigen::MatrixXd initial_second_moment(const Environment& env, const signal::ReferenceParams& ref);

// The previous kernel with its force/torque inputs replaced by rotor speeds (README: H_Ω =
// diag(I, ξ)ᵀ H diag(I, ξ), so K_Ω = ξ⁻¹ K).
void map_to_rotor_speeds(const Carry& previous, Eigen::MatrixXd* H_prev,
                         std::vector<std::string>* prev_names) {
  const auto* quad = previous.plant ? std::get_if<QuadrotorSpec>(previous.plant) : nullptr;
  if (quad == nullptr || quad->rotor_inputs)
    throw std::invalid_argument(
        "transfer.map_rotor_speeds needs a force/torque quadrotor stage before it");
  const Eigen::Matrix4d xi = plant::rotor_mapping(quad->params);
  const char* forces[4] = {"f_t", "tau_x", "tau_y", "tau_z"};
  const auto d = static_cast<Eigen::Index>(prev_names->size());
  Eigen::MatrixXd S = Eigen::MatrixXd::Identity(d, d);  // [X; u] = S [X; Ω]
  std::vector<int> cols;
  for (const char* f : forces) cols.push_back(plant::index_of(*prev_names, f));
  for (int c : cols)
    if (c < 0)
      throw std::invalid_argument(
          "transfer.map_rotor_speeds: the previous agent must drive f_t, tau_x, tau_y, tau_z");
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b)
      S(cols[static_cast<std::size_t>(a)], cols[static_cast<std::size_t>(b)]) = xi(a, b);
  *H_prev = S.transpose() * *H_prev * S;
  for (int a = 0; a < 4; ++a)
    (*prev_names)[static_cast<std::size_t>(cols[static_cast<std::size_t>(a)])] =
        "Omega" + std::to_string(a + 1);
}

// A new agent input j that the supervisor drove starts as the Q-function of the supervisor's
// row: q(X, u) = q_prev(X) + (u_j + k_s X)ᵀ h (u_j + k_s X) with h = H_jj, i.e. H_{u_j,X} = h k_s
// and H_XX += h k_sᵀ k_s. Then K starts with the supervisor's row and H stays positive
// semidefinite if the carried kernel was. Returns the number of inputs seeded.
int seed_from_supervisor(const Carry& previous, const std::vector<std::string>& kernel_names,
                         const std::vector<std::string>& agent_input_names, KernelTransfer* tr) {
  Eigen::MatrixXd& H = tr->H;
  int seeded = 0;
  for (std::size_t z = 0; z < kernel_names.size(); ++z) {
    if (tr->source_index[z] >= 0) continue;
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
    tr->source_index[z] = -2;
    ++seeded;
  }
  return seeded;
}

// The previous agent's gain K = H_uu⁻¹ H_uX from its final kernel (rows: its agent inputs, the
// last kernel signals; columns: the kernel's first signals, X); empty if H_uu is singular.
Eigen::MatrixXd previous_agent_gain(const Carry& previous) {
  const Eigen::Index d = previous.H.rows();
  const auto nx = static_cast<Eigen::Index>(previous.X_names.size());
  if (d <= nx || previous.H.cols() != d) return {};
  const Eigen::Index ma = d - nx;
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(previous.H.bottomRightCorner(ma, ma));
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return {};
  Eigen::MatrixXd K = ldlt.solve(previous.H.bottomLeftCorner(ma, nx));
  if (!K.allFinite()) return {};
  return K;
}

std::vector<std::string> agent_input_names(const agent::LqtTask& task,
                                           const plant::LtiModel& model) {
  std::vector<std::string> names;
  for (int i : task.agent_inputs) names.push_back(model.input_names[static_cast<std::size_t>(i)]);
  return names;
}

// H0: a stated initial policy, else the previous stage's kernel carried by signal name, else
// I or 0.
Eigen::MatrixXd initial_kernel(const StageSpec& spec, const agent::LqtTask& task,
                               const plant::LtiModel& model, const Eigen::MatrixXd& supervisor_K,
                               const Carry* previous, KernelTransfer* transfer, bool* transferred,
                               std::string* note) {
  if (auto H = initial_policy_kernel(spec, task, supervisor_K)) {
    static constexpr const char* kWhat[] = {
        "", "the stated gain K0 (H0 = [[I + K0'RK0, K0'R], [RK0, R]])",
        "the stated kernel (signals not named from initial_kernel)",
        "the LQT optimum of the stated prior model"};
    *note = std::string("initial policy: ") + kWhat[spec.initial_policy.index()];
    if (previous != nullptr && spec.transfer.enabled)
      *note += "; it wins over the previous stage's kernel, which is not transferred";
    return *H;
  }
  if (previous != nullptr && spec.transfer.enabled) {
    *transfer = transferred_kernel(spec.transfer, *previous, task.Z_names(),
                                   agent_input_names(task, model));
    *transferred = true;
    return transfer->H;
  }
  const Eigen::Index d = task.n + task.p + task.m_a();
  Eigen::MatrixXd H0 = Eigen::MatrixXd::Zero(d, d);
  if (spec.initial_kernel == NewEntries::kIdentity) H0.setIdentity();
  return H0;
}

}  // namespace

std::optional<Eigen::MatrixXd> initial_policy_kernel(const StageSpec& spec,
                                                     const agent::LqtTask& task,
                                                     const Eigen::MatrixXd& supervisor_K) {
  const std::vector<std::string> Z = task.Z_names();
  const Eigen::Index nx = task.n + task.p;
  return std::visit(
      Overloaded{
          [&](const NoInitialPolicy&) -> std::optional<Eigen::MatrixXd> { return std::nullopt; },
          [&](const InitialGain& g) -> std::optional<Eigen::MatrixXd> {
            Eigen::MatrixXd K0 = Eigen::MatrixXd::Zero(task.m_a(), nx);
            for (std::size_t i = 0; i < g.inputs.size(); ++i) {
              const int row = plant::index_of(Z, g.inputs[i]) - static_cast<int>(nx);
              if (row < 0)
                throw std::invalid_argument("initial_policy.inputs: \"" + g.inputs[i] +
                                            "\" is not an agent input");
              for (std::size_t j = 0; j < g.states.size(); ++j) {
                const int col = plant::index_of(task.X_names, g.states[j]);
                if (col < 0)
                  throw std::invalid_argument("initial_policy.states: \"" + g.states[j] +
                                              "\" is not a plant or reference state");
                K0(row, col) = g.K(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
              }
            }
            return agent::kernel_of_gain(K0, task.R);
          },
          [&](const InitialKernel& k) -> std::optional<Eigen::MatrixXd> {
            return curriculum::transfer_kernel(k.H, k.signals, Z,
                                               spec.initial_kernel == NewEntries::kIdentity)
                .H;
          },
          [&](const PriorModelPolicy& pm) -> std::optional<Eigen::MatrixXd> {
            plant::LtiParams prior;
            prior.A = pm.A;
            prior.B = pm.B;
            prior.discrete = pm.discrete;
            const agent::Optimum opt = agent::prior_model_optimum(task, prior, spec.dt, supervisor_K);
            if (!opt.ok())  // the config loader checks this, so it is not reached from a config
              throw std::invalid_argument("initial_policy: the prior model's LQT has no solution: " +
                                          opt.dare.message);
            return opt.H;
          },
      },
      spec.initial_policy);
}

KernelTransfer transferred_kernel(const TransferSpec& spec, const Carry& previous,
                                  const std::vector<std::string>& kernel_names,
                                  const std::vector<std::string>& agent_input_names) {
  Eigen::MatrixXd H_prev = previous.H;
  std::vector<std::string> prev_names = previous.kernel_names;
  std::string note;
  if (spec.map_rotor_speeds) {
    map_to_rotor_speeds(previous, &H_prev, &prev_names);
    note += "kernel mapped to rotor speeds (H_Omega = S'HS, K_Omega = xi^-1 K); ";
  }
  auto tr = curriculum::transfer_kernel(H_prev, prev_names, kernel_names,
                                        spec.new_entries == NewEntries::kIdentity);
  KernelTransfer out{tr.H, tr.source_index, ""};
  const int seeded = spec.new_inputs_from_supervisor
                         ? seed_from_supervisor(previous, kernel_names, agent_input_names, &out)
                         : 0;
  note += fmt::format("kernel transfer copied {} entries ({} signals carried, {} new, {} dropped)",
                      tr.copied_entries, tr.carried.size(), tr.added.size(), tr.dropped.size());
  if (seeded > 0)
    note += fmt::format("; {} new agent inputs start from the supervisor's gain", seeded);
  out.note = note;
  return out;
}

Eigen::MatrixXd supervisor_gain(const SupervisorSpec& spec, const agent::LqtTask& task,
                                std::string* note) {
  const auto ms = static_cast<Eigen::Index>(task.supervisor_inputs.size());
  Eigen::MatrixXd Ks = Eigen::MatrixXd::Zero(ms, task.n + task.p);
  if (ms == 0) return Ks;
  std::visit(
      Overloaded{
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

double gain_error(const Eigen::MatrixXd& K, const Eigen::MatrixXd& K_star) {
  if (K_star.size() == 0 || K.rows() != K_star.rows() || K.cols() != K_star.cols())
    return std::numeric_limits<double>::infinity();
  const double ref = K_star.norm();
  return ref > 0.0 ? (K - K_star).norm() / ref : (K - K_star).norm();
}

LearningAgent::LearningAgent(const StageSpec& spec, const Environment& env, const Carry* previous,
                             std::uint64_t seed, int stage_index)
    : task_(agent::make_lqt_task(env.model(), env.reference(), spec.task)),
      supervisor_K_(supervisor_gain(spec.supervisor, task_, &note_)),
      optimum_(agent::lqt_optimum(task_, supervisor_K_)),
      initial_H_(initial_kernel(spec, task_, env.model(), supervisor_K_, previous, &transfer_,
                                &transferred_, &initial_note_)),
      learner_(spec.learner, task_.n + task_.p, task_.m_a(), task_.gamma, initial_H_),
      learning_(spec.learner.learning),
      excitation_(signal::make_excitation(
          learning_ ? spec.excitation : signal::ExcitationParams{signal::NoExcitation{}}, task_.m,
          spec.dt, stream_seed(seed, stage_index, Stream::kExcitation))),
      K_full_(agent::full_gain(task_, learner_.K(), supervisor_K_)),
      e_(task_.m),
      Ky_(task_.m_a()),
      u_a_(task_.m_a()),
      Q1y_(task_.n + task_.p),
      Ru_a_(task_.m_a()) {
  if (!optimum_.ok()) note_ += "no optimum for the true model: " + optimum_.dare.message + "; ";
  model_based_ = spec.learner.algorithm == agent::Algorithm::kModelBased;
  task_est_ = task_;
  Sigma0_ = initial_second_moment(env, spec.reference);
  u_free_ = Eigen::VectorXd::Zero(task_.m);
  K_applied_ = K_full_;
  if (previous == nullptr || spec.transfer.hold == HoldSpec::kNone || !transferred_) return;
  // Agent inputs the previous stage drove (its supervisor; with kPolicy also its agent), with
  // that policy's gain row on this stage's X.
  const std::vector<std::string> names = agent_input_names(task_, env.model());
  const Eigen::MatrixXd K_prev = previous_agent_gain(*previous);
  std::vector<Eigen::VectorXd> rows;
  for (std::size_t a = 0; a < names.size(); ++a) {
    const int sup_row = plant::index_of(previous->supervisor_input_names, names[a]);
    const int z = plant::index_of(previous->kernel_names, names[a]);
    const bool was_agent = z >= 0;
    const std::vector<std::string>& cols = previous->X_names;
    Eigen::VectorXd k = Eigen::VectorXd::Zero(task_.n + task_.p);
    if (was_agent && spec.transfer.hold == HoldSpec::kPolicy && K_prev.size() > 0) {
      const auto row = z - (K_prev.cols());
      for (Eigen::Index c = 0; c < K_prev.cols(); ++c) {
        const int col = plant::index_of(task_.X_names, previous->kernel_names[static_cast<std::size_t>(c)]);
        if (col >= 0) k(col) = K_prev(row, c);
      }
    } else if (sup_row >= 0 && !was_agent) {
      for (std::size_t c = 0; c < cols.size(); ++c) {
        const int col = plant::index_of(task_.X_names, cols[c]);
        if (col >= 0) k(col) = previous->supervisor_K(sup_row, static_cast<Eigen::Index>(c));
      }
    } else {
      continue;
    }
    held_rows_.push_back(task_.agent_inputs[a]);
    rows.push_back(k);
  }
  hold_K_.resize(static_cast<Eigen::Index>(rows.size()), task_.n + task_.p);
  for (std::size_t h = 0; h < rows.size(); ++h)
    hold_K_.row(static_cast<Eigen::Index>(h)) = rows[h].transpose();
  holding_ = !held_rows_.empty();
  update_applied_gain();
}

void LearningAgent::update_applied_gain() {
  K_applied_ = K_full_;
  for (std::size_t h = 0; h < held_rows_.size(); ++h)
    K_applied_.row(held_rows_[h]) = hold_K_.row(static_cast<Eigen::Index>(h));
}

void LearningAgent::act(const Eigen::Ref<const Eigen::VectorXd>& y, Eigen::Ref<Eigen::VectorXd> u) {
  excitation_->sample(e_);
  learner_.act(y, Ky_);
  const auto& agent_in = task_.agent_inputs;
  const auto& sup_in = task_.supervisor_inputs;
  for (Eigen::Index i = 0; i < Ky_.size(); ++i) u(agent_in[static_cast<std::size_t>(i)]) = Ky_(i);
  for (std::size_t i = 0; i < sup_in.size(); ++i)
    u(sup_in[i]) = -supervisor_K_.row(static_cast<Eigen::Index>(i)).dot(y);
  u += e_;
  if (!holding_) return;
  u_free_ = u;
  for (std::size_t h = 0; h < held_rows_.size(); ++h)
    u(held_rows_[h]) = -hold_K_.row(static_cast<Eigen::Index>(h)).dot(y) + e_(held_rows_[h]);
}

double LearningAgent::cost(const Eigen::Ref<const Eigen::VectorXd>& y,
                           const Eigen::Ref<const Eigen::VectorXd>& u) {
  const auto& agent_in = task_.agent_inputs;
  for (Eigen::Index i = 0; i < u_a_.size(); ++i) u_a_(i) = u(agent_in[static_cast<std::size_t>(i)]);
  Q1y_.noalias() = task_.Q1 * y;
  Ru_a_.noalias() = task_.R * u_a_;
  return y.dot(Q1y_) + u_a_.dot(Ru_a_);
}

agent::UpdateOutcome LearningAgent::model_update() {
  agent::UpdateOutcome out;
  if (model_source_ == nullptr || !model_source_->valid) {
    out.status = agent::UpdateStatus::kRankDeficient;  // no identified model yet
    return out;
  }
  const sysid::UncertainModel& m = *model_source_;
  const Eigen::Index n = task_.n, p = task_.p;
  if (!m.A.allFinite() || !m.B.allFinite() || !m.F.allFinite()) {
    out.status = agent::UpdateStatus::kNonFinite;
    return out;
  }
  task_est_.T.topLeftCorner(n, n) = m.A;
  if (p > 0) task_est_.T.bottomRightCorner(p, p) = m.F;
  task_est_.B1.topRows(n) = m.B;
  if (model_solve_) model_solve_(true);
  const agent::Optimum ce = agent::lqt_optimum(task_est_, supervisor_K_);
  if (model_solve_) model_solve_(false);
  if (!ce.ok() || ce.H.rows() != task_.d()) {
    out.status = agent::UpdateStatus::kNoRiccatiSolution;
    return out;
  }
  return learner_.accept_kernel(ce.H);
}

double LearningAgent::suboptimality(const Eigen::MatrixXd& K) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (!optimum_.ok() || K.rows() != task_.m_a() || K.cols() != task_.n + task_.p)
    return std::numeric_limits<double>::quiet_NaN();
  const Eigen::MatrixXd K_full = agent::full_gain(task_, K, supervisor_K_);
  if (!K_full.allFinite()) return kInf;
  // The closed loop of the augmented state and its stage cost XᵀMX, M = Q1 + KᵀRK.
  const Eigen::MatrixXd A_cl = task_.T - task_.B1 * K_full;
  const Eigen::MatrixXd M = task_.Q1 + K.transpose() * task_.R * K;
  if (!(std::sqrt(task_.gamma) * linalg::spectral_radius(A_cl) < 1.0)) return kInf;
  // P = Σ_k γᵏ (A_clᵀ)ᵏ M A_clᵏ by doubling: P ← P + g Aᵀ P A, A ← A², g ← g², from P = M.
  Eigen::MatrixXd P = M, A = A_cl;
  double g = task_.gamma;
  for (int it = 0; it < 100; ++it) {
    const Eigen::MatrixXd dP = g * (A.transpose() * P * A);
    P += dP;
    A = A * A;
    g *= g;
    if (!P.allFinite()) return kInf;
    if (dP.norm() <= 1e-15 * P.norm()) break;
  }
  P = 0.5 * (P + P.transpose());
  const double J = (P * Sigma0_).trace();
  const double J_star = (optimum_.dare.X * Sigma0_).trace();
  if (!(J_star > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  // J ≥ J* up to rounding; a negative difference of rounding size is reported as 0.
  return std::max(0.0, (J - J_star) / J_star);
}

namespace {
// E[X0 X0ᵀ] of X0 = [x0; r0]: x0_i uniform in [lo_i, hi_i], independent; each sinusoid's state
// [a sin φ, aω cos φ] with φ uniform in [φ_lo, φ_hi] (fixed when equal), independent.
Eigen::MatrixXd initial_second_moment(const Environment& env, const signal::ReferenceParams& ref) {
  const Eigen::VectorXd& lo = env.initial_lower();
  const Eigen::VectorXd& hi = env.initial_upper();
  const Eigen::Index n = lo.size();
  const Eigen::Index p = env.reference().p();
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(n + p);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(n + p, n + p);
  mean.head(n) = 0.5 * (lo + hi);
  for (Eigen::Index i = 0; i < n; ++i) S(i, i) = (hi(i) - lo(i)) * (hi(i) - lo(i)) / 12.0;
  Eigen::Index k = n;
  for (const signal::Sinusoid& s : ref.sinusoids) {
    const double a = s.amplitude, b = s.amplitude * s.omega;
    const double L = s.phase_hi - s.phase_lo;
    double Es, Ec, Ess, Ecc, Esc;
    if (L > 0.0) {
      const double l = s.phase_lo, h = s.phase_hi;
      Es = (std::cos(l) - std::cos(h)) / L;
      Ec = (std::sin(h) - std::sin(l)) / L;
      Ess = 0.5 - (std::sin(2 * h) - std::sin(2 * l)) / (4 * L);
      Ecc = 0.5 + (std::sin(2 * h) - std::sin(2 * l)) / (4 * L);
      Esc = (std::cos(2 * l) - std::cos(2 * h)) / (4 * L);
    } else {
      Es = std::sin(s.phase_lo);
      Ec = std::cos(s.phase_lo);
      Ess = Es * Es;
      Ecc = Ec * Ec;
      Esc = Es * Ec;
    }
    if (k + 2 > n + p) break;  // sizes disagree: not reached (the reference builds p)
    mean(k) = a * Es;
    mean(k + 1) = b * Ec;
    // Covariance of this oscillator's two states (its own moments minus the mean's product).
    S(k, k) = a * a * Ess - mean(k) * mean(k);
    S(k + 1, k + 1) = b * b * Ecc - mean(k + 1) * mean(k + 1);
    S(k, k + 1) = S(k + 1, k) = a * b * Esc - mean(k) * mean(k + 1);
    k += 2;
  }
  Eigen::MatrixXd moment = S + mean * mean.transpose();
  if (!(moment.trace() > 0.0)) moment.setIdentity();
  return moment;
}
}  // namespace

agent::UpdateOutcome LearningAgent::observe(const Eigen::Ref<const Eigen::VectorXd>& y, double cost,
                                            const Eigen::Ref<const Eigen::VectorXd>& y_next) {
  if (model_based_ && (!learning_ || !learner_.update_due())) return {};
  const agent::UpdateOutcome outcome =
      model_based_ ? model_update() : learner_.observe(y, u_a_, cost, y_next);
  if (outcome.updated()) {
    agent::full_gain(task_, learner_.K(), supervisor_K_, K_full_);
    // A new gain is flown on the held inputs only once the filter would approve it again.
    if (!held_rows_.empty()) {
      holding_ = true;
      update_applied_gain();
    }
  }
  return outcome;
}

}  // namespace scl::experiment
