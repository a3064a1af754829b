#include "experiment/recorder.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "safety/safe_set.hpp"

namespace scl::experiment {

namespace {

// Coverage counts a true parameter as inside its bound up to rounding: noise-free data give
// bounds at rounding level, where the literal comparison is a coin toss.
constexpr double kCoverageTolerance = 1e-9;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

Recorder::Recorder(const StageSpec& spec, std::uint64_t seed, int stage_index,
                   const Environment& env, const LearningAgent& agent, const SafetySetup& safety,
                   const ModelHandoff& handoff, spdlog::logger* log, RecordSink* sink)
    : stage_index_(stage_index),
      log_(log),
      sss_(safety.filter->sss()),
      C1_(agent.task().C1),
      rmse_from_(spec.rmse_after - 1e-9 * spec.dt),
      record_every_(std::max(1, spec.sysid.record_every)),
      capacity_(spec.steps() * spec.episodes),
      A_true_(env.model().A),
      B_true_(env.model().B),
      F_true_(env.reference().F()),
      radius_of_(agent.task()),
      sink_(sink) {
  rec_.name = spec.name;
  rec_.dt = spec.dt;
  rec_.seed = seed;
  rec_.record = spec.record;
  switch (spec.record.level) {
    case RecordLevel::kFull: stride_ = 1; break;
    case RecordLevel::kDecimated: stride_ = std::max<std::int64_t>(1, spec.record.every); break;
    case RecordLevel::kSummary: stride_ = 0; break;
  }
  sysid_stride_ = static_cast<std::int64_t>(record_every_) * stride_;
  streaming_ = sink_ != nullptr && stride_ != 0;
  name_signals(spec, env, agent);
  rec_.restricted_names = safety.restricted_names;
  rec_.sysid_names = handoff.parameter_names();
  rec_.supervisor_K = agent.supervisor_K();
  rec_.metrics.note = agent.note();
  rec_.metrics.optimum_ok = agent.optimum().ok();
  if (agent.optimum().ok()) {
    rec_.optimum_H = agent.optimum().H;
    rec_.optimum_K = agent.optimum().K;
  }
  rec_.initial_H = agent.initial_H();
  rec_.transfer_note = agent.initial_note();  // a stated initial policy (transfer not applied)
  if (const KernelTransfer* tr = agent.transfer()) {
    rec_.transfer_source = tr->source_index;
    rec_.transfer_note = tr->note;
  }
  size_buffers(capacity_, agent, handoff);
  err_.resize(C1_.rows());
  sq_err_ = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(tracking_rows_.size()));
  if (sink_ != nullptr) {
    StreamExpectation expect;
    expect.step_rows = rec_.record.rows(capacity_);
    expect.sysid_rows = expected_sysid_rows(capacity_);
    expect.update_rows = agent.learning() && rec_.record.per_update_matrices()
                             ? agent.learner().max_updates(capacity_)
                             : 0;
    sink_->begin_stage(stage_index_, rec_, expect);
  }
}

void Recorder::name_signals(const StageSpec& spec, const Environment& env,
                            const LearningAgent& agent) {
  const agent::LqtTask& task = agent.task();
  rec_.state_names = env.model().state_names;
  rec_.input_names = env.model().input_names;
  rec_.reference_names = env.reference().names();
  for (int i : task.agent_inputs)
    rec_.agent_input_names.push_back(env.model().input_names[static_cast<std::size_t>(i)]);
  for (int i : task.supervisor_inputs)
    rec_.supervisor_input_names.push_back(env.model().input_names[static_cast<std::size_t>(i)]);
  rec_.kernel_names = task.Z_names();
  for (std::size_t e = 0; e < spec.task.errors.size(); ++e)
    if (!spec.task.errors[e].reference.empty()) {
      tracking_rows_.push_back(static_cast<Eigen::Index>(e));
      rec_.tracking_names.push_back(spec.task.errors[e].state + "-" +
                                    spec.task.errors[e].reference);
    }
}

void Recorder::size_buffers(std::int64_t total, const LearningAgent& agent,
                            const ModelHandoff& handoff) {
  const agent::LqtTask& task = agent.task();
  const Eigen::Index n = task.n, p = task.p, m = task.m, ma = task.m_a(), nx = n + p;
  const std::int64_t steps = total;
  total = rec_.record.rows(steps);  // the rows the level keeps
  if (streaming_) total = std::min(total, stream_block_rows(total, kStreamBlockRows));  // a block
  block_rows_ = total;
  rec_.t.resize(total);
  rec_.episode.resize(total);
  rec_.x.resize(total, n);
  rec_.x_meas.resize(total, n);
  rec_.r.resize(total, p);
  rec_.u.resize(total, m);
  rec_.u_agent.resize(total, m);
  rec_.cost.resize(total);
  const auto N = static_cast<std::size_t>(total);
  rec_.safety_mode.assign(N, -1);
  const auto nr = static_cast<Eigen::Index>(rec_.restricted_names.size());
  rec_.sss_lower.resize(total, nr);
  rec_.sss_upper.resize(total, nr);
  rec_.backup_steps_left.assign(N, 0);
  rec_.candidates_tried.assign(N, 0);
  rec_.backup_index.assign(N, -1);
  rec_.backup_source.assign(N, 0);
  const auto nparams = static_cast<Eigen::Index>(rec_.sysid_names.size());
  sysid_capacity_ = handoff.enabled() && sysid_stride_ > 0 ? steps / sysid_stride_ + 1 : 0;
  sysid_block_ = streaming_ ? std::min(sysid_capacity_, stream_block_rows(expected_sysid_rows(steps),
                                                                           kStreamBlockRows))
                           : sysid_capacity_;
  rec_.sysid_estimate.resize(sysid_block_, nparams);
  rec_.sysid_bound.resize(sysid_block_, nparams);
  rec_.sysid_t.reserve(static_cast<std::size_t>(sysid_block_));
  rec_.sysid_coverage.reserve(static_cast<std::size_t>(sysid_block_));
  // One entry per epoch that can end in this stage (one observation per step), trimmed to
  // the attempted updates in finish().
  const std::size_t updates =
      agent.learning() ? static_cast<std::size_t>(agent.learner().max_updates(steps)) : 0;
  if (!rec_.record.per_update_matrices()) {  // summary: the compact history only
    rec_.history.t.reserve(updates);
    rec_.history.gain_error.reserve(updates);
    rec_.history.status.reserve(updates);
    return;
  }
  KernelUpdate sized;
  sized.H.resize(nx + ma, nx + ma);
  sized.K.resize(ma, nx);
  rec_.updates.assign(
      streaming_ ? std::min(updates, static_cast<std::size_t>(stream_block_rows(
                                         static_cast<std::int64_t>(updates), kStreamBlockUpdates)))
                 : updates,
      sized);
}

void Recorder::proposal(std::int64_t k, const Eigen::Ref<const Eigen::VectorXd>& u) {
  if (stride_ == 0 || k % stride_ != 0) return;
  rec_.u_agent.row(k / stride_ - block_first_) = u.transpose();
}

void Recorder::step(std::int64_t k, double t, int episode, const Environment& env,
                    const Eigen::Ref<const Eigen::VectorXd>& y,
                    const Eigen::Ref<const Eigen::VectorXd>& u, double cost,
                    const safety::Decision& decision) {
  if (decision.intervened()) ++rec_.metrics.interventions;
  switch (decision.mode) {
    case safety::Mode::kInactive: break;
    case safety::Mode::kApprove: ++rec_.metrics.filter_approve; break;
    case safety::Mode::kSuggest: ++rec_.metrics.filter_suggest; break;
    case safety::Mode::kBackup: ++rec_.metrics.filter_backup; break;
    case safety::Mode::kLastResort: ++rec_.metrics.filter_last_resort; break;
  }
  const Eigen::VectorXd& x = env.x();
  const Eigen::Index n = x.size();
  if (stride_ != 0 && k % stride_ == 0) {
    const std::int64_t row = k / stride_ - block_first_;
    const auto ri = static_cast<std::size_t>(row);
    rec_.safety_mode[ri] = static_cast<std::int8_t>(decision.mode);
    rec_.backup_steps_left[ri] = decision.backup_steps_left;
    rec_.candidates_tried[ri] = decision.candidates_tried;
    rec_.backup_index[ri] = decision.backup_index;
    rec_.backup_source[ri] = static_cast<std::int8_t>(decision.backup_source);
    if (sss_ != nullptr) {
      rec_.sss_lower.row(row) = sss_->lower().transpose();
      rec_.sss_upper.row(row) = sss_->upper().transpose();
    }
    rec_.t(row) = t;
    rec_.episode(row) = episode;
    rec_.x.row(row) = x.transpose();
    rec_.x_meas.row(row) = y.head(n).transpose();
    rec_.r.row(row) = env.r().transpose();
    rec_.u.row(row) = u.transpose();
    rec_.cost(row) = cost;
    if (streaming_ && row + 1 == block_rows_) {
      sink_->steps(rec_, block_rows_);
      block_first_ += block_rows_;
    }
  }

  certified_ = certified_ || decision.mode == safety::Mode::kApprove ||
               decision.mode == safety::Mode::kSuggest;
  if (env.in_fatal_set()) {
    ++rec_.metrics.fss_entries;
    if (decision.mode == safety::Mode::kInactive) ++rec_.metrics.fss_entries_unfiltered;
    if (certified_) ++rec_.metrics.fss_entries_certified;
  }
  err_.noalias() = C1_.leftCols(n) * x;
  err_.noalias() += C1_.rightCols(env.r().size()) * env.r();
  if (t >= rmse_from_) {
    ++rmse_steps_;
    for (std::size_t j = 0; j < tracking_rows_.size(); ++j) {
      const double v = err_(tracking_rows_[j]);
      sq_err_(static_cast<Eigen::Index>(j)) += v * v;
    }
  }
}

void Recorder::identification(std::int64_t k, double t, ModelHandoff::Step step,
                              const sysid::UncertainModel& est) {
  if (step.new_model && rec_.metrics.first_model_time < 0) rec_.metrics.first_model_time = t;
  if (sysid_stride_ == 0 || k % sysid_stride_ != 0 || sysid_total_ >= sysid_capacity_) return;
  ++sysid_total_;
  const std::int64_t row = rec_.sysid_rows++;
  rec_.sysid_t.push_back(t);
  if (!step.valid) {
    rec_.sysid_estimate.row(row).setConstant(kNaN);
    rec_.sysid_bound.row(row).setConstant(kNaN);
    rec_.sysid_coverage.push_back(kNaN);
    return end_sysid_row();
  }
  Eigen::Index c = 0;
  for (const Eigen::MatrixXd* M : {&est.A, &est.B, &est.F})
    for (Eigen::Index i = 0; i < M->rows(); ++i)
      for (Eigen::Index j = 0; j < M->cols(); ++j) rec_.sysid_estimate(row, c++) = (*M)(i, j);
  c = 0;
  for (const Eigen::MatrixXd* M : {&est.dA, &est.dB, &est.dF})
    for (Eigen::Index i = 0; i < M->rows(); ++i)
      for (Eigen::Index j = 0; j < M->cols(); ++j) rec_.sysid_bound(row, c++) = (*M)(i, j);
  rec_.sysid_coverage.push_back(
      sysid::coverage(est, A_true_, B_true_, F_true_, kCoverageTolerance));
  end_sysid_row();
}

std::int64_t Recorder::expected_sysid_rows(std::int64_t steps) const {
  // identification() keeps step k when k % sysid_stride_ == 0, up to sysid_capacity_ rows.
  return sysid_capacity_ > 0 ? std::min(sysid_capacity_, (steps + sysid_stride_ - 1) / sysid_stride_) : 0;
}

void Recorder::end_sysid_row() {
  if (!streaming_ || rec_.sysid_rows < sysid_block_) return;
  sink_->identifications(rec_, rec_.sysid_rows);
  rec_.sysid_rows = 0;
  rec_.sysid_t.clear();  // keeps the capacity
  rec_.sysid_coverage.clear();
}

void Recorder::update(double t, const agent::UpdateOutcome& o, const LearningAgent& agent) {
  const double error =
      agent.optimum().ok() ? gain_error(agent.learner().K(), agent.optimum().K) : kNaN;
  if (!rec_.record.per_update_matrices()) {
    // push_back within the capacity reserved for every epoch that can end: no allocation.
    rec_.history.t.push_back(t);
    rec_.history.status.push_back(static_cast<std::int32_t>(o.status));
    rec_.history.gain_error.push_back(error);
  } else {
    if (update_count_ == rec_.updates.size()) rec_.updates.emplace_back();  // not reached: sized
    KernelUpdate& up = rec_.updates[update_count_++];
    up.t = t;
    up.status = static_cast<int>(o.status);
    up.condition = o.condition;
    up.rank = static_cast<int>(o.rank);
    up.H = agent.learner().H();
    up.K = agent.learner().K();
    up.gain_error = error;
    up.closed_loop_radius = radius_of_(agent.full_gain());
    if (streaming_ && update_count_ == rec_.updates.size()) {
      sink_->updates(rec_, update_count_);
      update_count_ = 0;
    }
  }
  if (o.updated()) {
    ++rec_.metrics.updates_accepted;
  } else {
    ++rec_.metrics.updates_rejected;
    StageMetrics& m = rec_.metrics;
    switch (o.status) {
      case agent::UpdateStatus::kCollecting:
      case agent::UpdateStatus::kAccepted: break;  // not reached: attempted and rejected
      case agent::UpdateStatus::kRankDeficient: ++m.rejected_rank_deficient; break;
      case agent::UpdateStatus::kIllConditioned: ++m.rejected_ill_conditioned; break;
      case agent::UpdateStatus::kNonFinite: ++m.rejected_non_finite; break;
      case agent::UpdateStatus::kSingularHuu: ++m.rejected_singular_huu; break;
      case agent::UpdateStatus::kIndefiniteHuu: ++m.rejected_indefinite_huu; break;
      case agent::UpdateStatus::kNoRiccatiSolution: ++m.rejected_no_riccati; break;
    }
    if (log_)
      log_->debug("stage {} t={:.2f}: epoch rejected: {} (condition {:.3g}); kernel kept",
                  stage_index_, t, agent::to_string(o.status), o.condition);
  }
}

void Recorder::diverged(double t, int episode, double limit) {
  rec_.metrics.diverged = true;
  diverged_t_ = t;
  diverged_episode_ = episode;
  diverged_limit_ = limit;
}

StageRecord Recorder::finish(std::int64_t steps, const LearningAgent& agent,
                             const ModelHandoff& handoff,
                             std::chrono::steady_clock::time_point wall_start) {
  rec_.steps = steps;
  if (streaming_) {
    // The last, partial blocks; then the buffers go (the record keeps what is not streamed).
    const std::int64_t rows = rec_.record.rows(steps) - block_first_;
    if (rows > 0) sink_->steps(rec_, rows);
    if (rec_.sysid_rows > 0) sink_->identifications(rec_, rec_.sysid_rows);
    if (rec_.record.per_update_matrices() && update_count_ > 0) sink_->updates(rec_, update_count_);
    update_count_ = 0;
    rec_.sysid_rows = 0;
    rec_.t.resize(0);
    rec_.episode.resize(0);
    for (RowMatrix* m : {&rec_.x, &rec_.x_meas, &rec_.r, &rec_.u, &rec_.u_agent, &rec_.sss_lower,
                         &rec_.sss_upper, &rec_.sysid_estimate, &rec_.sysid_bound})
      m->resize(0, m->cols());
    rec_.cost.resize(0);
    for (auto* v : {&rec_.safety_mode, &rec_.backup_source}) std::vector<std::int8_t>().swap(*v);
    for (auto* v : {&rec_.backup_steps_left, &rec_.candidates_tried, &rec_.backup_index})
      std::vector<std::int32_t>().swap(*v);
    std::vector<double>().swap(rec_.sysid_t);
    std::vector<double>().swap(rec_.sysid_coverage);
    rec_.streamed = true;
  }
  if (rec_.metrics.diverged)
    rec_.metrics.note += fmt::format(
        "state diverged at t={:.6f} s of episode {} (a state beyond divergence_limit = {:g} or not "
        "finite); stage ended early; ",
        diverged_t_, diverged_episode_, diverged_limit_);
  if (rec_.record.per_update_matrices()) rec_.updates.resize(update_count_);
  StageMetrics& mt = rec_.metrics;
  if (handoff.enabled() && handoff.model().valid) {
    mt.sysid_coverage =
        sysid::coverage(handoff.model(), A_true_, B_true_, F_true_, kCoverageTolerance);
    rec_.final_model = handoff.model();
  }
  if (handoff.enabled()) mt.prior_conflicts = handoff.prior_conflicts();
  mt.closed_loop_radius = agent::closed_loop_radius(agent.task(), agent.full_gain());
  mt.stabilising = mt.closed_loop_radius < 1.0;
  // A stage that learns nothing (agent.learning: false) has no learned gain to judge.
  const bool judged = agent.learning() && agent.optimum().ok();
  mt.gain_error = judged ? gain_error(agent.learner().K(), agent.optimum().K) : kNaN;
  mt.cost_suboptimality = judged ? agent.suboptimality(agent.learner().K()) : kNaN;
  const auto rows = static_cast<Eigen::Index>(tracking_rows_.size());
  if (rows > 0 && rmse_steps_ > 0) {
    mt.tracking_rmse_per_signal = (sq_err_ / static_cast<double>(rmse_steps_)).cwiseSqrt();
    mt.tracking_rmse = std::sqrt(sq_err_.sum() / static_cast<double>(rmse_steps_ * rows));
  } else {
    mt.tracking_rmse_per_signal = Eigen::VectorXd::Zero(rows);
    mt.tracking_rmse = kNaN;
  }
  mt.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  rec_.final_H = agent.learner().H();
  rec_.final_K = agent.learner().K();
  if (sink_ != nullptr) sink_->end_stage(stage_index_, rec_);
  return std::move(rec_);
}

}  // namespace scl::experiment
