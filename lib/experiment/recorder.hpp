#pragma once
// The only writer of a stage's StageRecord (SPEC §9, the README's HDF5 layout): it sizes every
// buffer when the stage is set up, so recording a step, an identified model or a kernel update
// copies into place and does not allocate, and it accumulates the metrics (FSS counts, tracking
// RMSE, interventions) that finish() completes.
#include <Eigen/Dense>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "experiment/environment.hpp"
#include "experiment/learning_agent.hpp"
#include "experiment/model_handoff.hpp"
#include "experiment/record.hpp"
#include "experiment/safety_setup.hpp"
#include "safety/safety_filter.hpp"

namespace spdlog {
class logger;
}

namespace scl::experiment {

class Recorder {
 public:
  /// Sizes the record for spec.episodes · spec.steps() steps at spec.record's level. `log` (may be null) gets a debug
  /// line per rejected epoch. With a `sink` the growing series (per-step rows, identification
  /// rows, kernel updates) are sized to one block (kStreamBlockRows, kStreamBlockUpdates) and
  /// handed to the sink whenever a block is full, and at finish(); the sink gets begin_stage here.
  Recorder(const StageSpec& spec, std::uint64_t seed, int stage_index, const Environment& env,
           const LearningAgent& agent, const SafetySetup& safety, const ModelHandoff& handoff,
           spdlog::logger* log = nullptr, RecordSink* sink = nullptr);
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  /// Steps the stage can simulate (episodes · steps per episode).
  std::int64_t capacity() const { return capacity_; }

  // Each of the following records step k < capacity() and does not allocate (a full block is
  // handed to the sink, which may do I/O into buffers it sized before). The per-step
  // series keep the steps the stage's record level keeps (RecordSpec); the counts every step.
  /// The input proposed by the agent and supervisor, before saturation and the filter.
  void proposal(std::int64_t k, const Eigen::Ref<const Eigen::VectorXd>& u);
  /// Step k at time t of an episode, before the environment steps: its true state and
  /// reference, the measurement y, the applied input u with its cost, the filter's decision.
  void step(std::int64_t k, double t, int episode, const Environment& env,
            const Eigen::Ref<const Eigen::VectorXd>& y, const Eigen::Ref<const Eigen::VectorXd>& u,
            double cost, const safety::Decision& decision);
  /// The identifier after step k's transition, which ends at t; a row every record_every steps.
  void identification(std::int64_t k, double t, ModelHandoff::Step step,
                      const sysid::UncertainModel& estimate);
  /// An attempted kernel update at t, after the agent has taken it (or kept its kernel).
  void update(double t, const agent::UpdateOutcome& outcome, const LearningAgent& agent);

  /// The stage ended early with the state diverged at t of `episode`, a state beyond `limit` or
  /// not finite (the note is written by finish(); does not allocate).
  void diverged(double t, int episode, double limit);
  /// The held inputs were handed to the agent at time t of the episode.
  void hold_released(double t) {
    if (rec_.metrics.hold_release_time < 0) rec_.metrics.hold_release_time = t;
  }
  /// This step flew the held inputs with the supervisor.
  void held() { ++rec_.metrics.held_steps; }
  /// The record of the `steps` steps simulated, with the final metrics and kernel; with a sink,
  /// hands it the last blocks and then the record (end_stage), whose streamed series are empty.
  StageRecord finish(std::int64_t steps, const LearningAgent& agent, const ModelHandoff& handoff,
                     std::chrono::steady_clock::time_point wall_start);

 private:
  void name_signals(const StageSpec& spec, const Environment& env, const LearningAgent& agent);
  void size_buffers(std::int64_t total, const LearningAgent& agent, const ModelHandoff& handoff);
  void end_sysid_row();
  std::int64_t expected_sysid_rows(std::int64_t steps) const;

  StageRecord rec_;
  double diverged_t_{0.0};
  int diverged_episode_{0};
  double diverged_limit_{0.0};
  int stage_index_;
  spdlog::logger* log_;
  const safety::SafeSet* sss_;
  Eigen::MatrixXd C1_;                       ///< tracking errors of the task
  std::vector<Eigen::Index> tracking_rows_;  ///< the errors with a reference
  double rmse_from_;                         ///< s within an episode
  int record_every_;
  std::int64_t capacity_{0};
  /// Steps between kept per-step rows: 1 full, `every` decimated, 0 summary (none kept).
  std::int64_t stride_{1};
  std::int64_t sysid_stride_{1};  ///< steps between kept identification rows (0: none)
  std::int64_t sysid_capacity_{0};
  std::size_t update_count_{0};  ///< updates in rec_.updates (the current block when streaming)
  std::int64_t rmse_steps_{0};
  bool certified_{false};  ///< the filter has certified an action
  Eigen::MatrixXd A_true_, B_true_, F_true_;
  agent::ClosedLoopRadius radius_of_;
  Eigen::VectorXd err_, sq_err_;
  RecordSink* sink_;
  bool streaming_{false};           ///< a sink and a level with series: rows go out in blocks
  std::int64_t block_rows_{0};      ///< per-step rows a block holds (the buffers' rows)
  std::int64_t block_first_{0};     ///< per-step rows handed to the sink so far
  std::int64_t sysid_total_{0};     ///< identification rows recorded in the stage
  std::int64_t sysid_block_{0};     ///< identification rows a block holds
};

}  // namespace scl::experiment
