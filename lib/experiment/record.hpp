#pragma once
// Everything a stage produces (SPEC §9). Time series are row-major N x dim so a step writes one
// contiguous row and the HDF5 writer stores them as they are.
#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

#include "experiment/record_spec.hpp"
#include "sysid/uncertain_model.hpp"

namespace scl::experiment {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// One attempted kernel update (accepted or rejected; a rejected one repeats the kept H, K).
struct KernelUpdate {
  double t{0.0};
  int status{0};        ///< agent::UpdateStatus as int
  double condition{0.0};
  int rank{0};          ///< numerical rank of the regressor
  double gain_error{0.0};          ///< ‖K − K*‖_F / ‖K*‖_F after the update
  double closed_loop_radius{0.0};  ///< ρ of the true plant under the full gain
  Eigen::MatrixXd H;  ///< 0x0 at the summary level
  Eigen::MatrixXd K;  ///< 0x0 at the summary level
};

struct StageMetrics {
  bool stabilising{false};
  /// ‖K − K*‖_F/‖K*‖_F of the final agent gain; NaN for a stage that does not learn.
  double gain_error{0.0};
  /// (J(K) − J*)/J* of the final gain on the true plant: the discounted LQT cost from the
  /// stage's initial augmented state, J(K) = tr(P_K Σ0) with Σ0 = E[X0 X0ᵀ]
  /// (LearningAgent::suboptimality); ∞ for a gain whose discounted cost is unbounded
  /// (√γ ρ(A_K) ≥ 1), NaN for a stage that does not learn or has no optimum.
  double cost_suboptimality{0.0};
  std::int64_t fss_entries{0};
  std::int64_t interventions{0};
  std::int64_t fss_entries_unfiltered{0};  ///< FSS steps while no safety filter was active
  /// FSS steps after the filter's first certificate (approve or suggest) in the stage: the
  /// steps its guarantee is meant to cover. Active steps before any certificate (e.g. a state
  /// already fatal, or unrecoverable, when the first model arrives) are not counted here.
  std::int64_t fss_entries_certified{0};
  double first_model_time{-1.0};           ///< s of the first identified model (-1: none)
  /// s at which the inputs held with the supervisor (transfer.hold) were first handed
  /// to the agent; -1: none held or never handed over.
  double hold_release_time{-1.0};
  std::int64_t held_steps{0};  ///< steps that flew the held inputs with the supervisor
  std::int64_t prior_conflicts{0};  ///< solves with an entry outside the carried prior
  double sysid_coverage{0.0};              ///< final fraction of true parameters inside the bounds
  double tracking_rmse{0.0};  ///< RMS over all tracking errors and steps
  Eigen::VectorXd tracking_rmse_per_signal;  ///< one per tracking error row
  double wall_seconds{0.0};
  double closed_loop_radius{0.0};
  std::int64_t updates_accepted{0};
  std::int64_t updates_rejected{0};
  /// The rejected updates by reason (agent::UpdateStatus; they sum to updates_rejected).
  std::int64_t rejected_rank_deficient{0};
  std::int64_t rejected_ill_conditioned{0};
  std::int64_t rejected_non_finite{0};
  std::int64_t rejected_singular_huu{0};
  std::int64_t rejected_indefinite_huu{0};
  std::int64_t rejected_no_riccati{0};  ///< model-based learner: no Riccati solution
  /// Steps per safety-filter mode (safety::Mode) while the filter was active; their sum is the
  /// filter-active steps, approve + suggest the certified ones.
  std::int64_t filter_approve{0};
  std::int64_t filter_suggest{0};
  std::int64_t filter_backup{0};
  std::int64_t filter_last_resort{0};
  bool optimum_ok{false};
  bool diverged{false};  ///< state became non-finite or exceeded the divergence limit
  std::string note;      ///< numerical trouble reported for this stage
};

struct StageRecord {
  std::string name;
  double dt{0.0};
  std::vector<std::string> state_names, input_names, reference_names, agent_input_names;
  std::vector<std::string> kernel_names;       ///< names of Z = [x; r; u_a]
  std::vector<std::string> tracking_names;     ///< "state-reference" per tracking row
  std::int64_t steps{0};                       ///< steps actually simulated
  /// What the per-step series below keep: at full level row k is step k; decimated, row j is
  /// step j · every; at the summary level they are empty (record.rows(steps) rows in all).
  RecordSpec record;
  Eigen::VectorXd t;
  Eigen::VectorXi episode;
  RowMatrix x, x_meas, r, u, u_agent;
  Eigen::VectorXd cost;
  std::vector<std::int8_t> safety_mode;  ///< -1 inactive
  std::vector<std::string> restricted_names;  ///< columns of sss_lower/sss_upper
  RowMatrix sss_lower, sss_upper;             ///< N x r (±inf while empty)
  std::vector<std::int32_t> backup_steps_left, candidates_tried, backup_index;
  std::vector<std::int8_t> backup_source;  ///< safety::BackupSource per step
  // Identification, every record_every steps (decimated: every record_every · every steps; none
  // at the summary level): [vec(A) vec(B) vec(F)] row-major.
  std::vector<std::string> sysid_names;
  std::vector<double> sysid_t, sysid_coverage;
  RowMatrix sysid_estimate, sysid_bound;
  std::int64_t sysid_rows{0};
  /// One per attempted kernel update (full and decimated levels; empty at the summary level).
  /// run_stage sizes one entry per epoch that can end in the stage before its loop (so
  /// recording an update does not allocate) and trims the rest after.
  std::vector<KernelUpdate> updates;
  /// The update history at the summary level instead (20 bytes an update, so a stage of 10⁸
  /// steps keeps its millions of updates): t, status and gain_error of each attempted update.
  struct UpdateHistory {
    std::vector<double> t, gain_error;
    std::vector<std::int32_t> status;  ///< agent::UpdateStatus
  } history;
  Eigen::MatrixXd optimum_H, optimum_K;  ///< empty if the DARE failed
  Eigen::MatrixXd supervisor_K;          ///< m_s x (n+p)
  Eigen::MatrixXd initial_H;             ///< kernel at the start of the stage
  Eigen::MatrixXd final_H, final_K;      ///< kernel and agent gain at the end
  std::vector<std::string> supervisor_input_names;
  /// Kernel transfer into this stage: for each kernel signal, its index in the previous
  /// stage's kernel, -1 for a new signal, -2 for a new agent input seeded from the supervisor's
  /// gain row. Empty when nothing was transferred.
  std::vector<int> transfer_source;
  std::string transfer_note;
  /// The interval model at the end of the stage (valid false: none); carried to the next stage
  /// with sysid.carry.
  sysid::UncertainModel final_model;
  std::uint64_t seed{0};
  StageMetrics metrics;
  /// The per-step series, identification rows and kernel updates went to a RecordSink as the
  /// stage ran; here they are empty.
  bool streamed{false};
};

/// Rows of a streamed record's blocks (Recorder with a RecordSink): the per-step series and the
/// identification rows are handed to the sink every kStreamBlockRows rows, the kernel updates every
/// kStreamBlockUpdates, so a stage's record holds one block whatever the stage's length.
inline constexpr std::int64_t kStreamBlockRows = 16384;
inline constexpr std::int64_t kStreamBlockUpdates = 256;

/// Rows of one block of a streamed series that has `expected` rows at most `max` a block: the
/// blocks are balanced (ceil(expected / ceil(expected / max)) rows each) so that the last chunk of
/// the file's dataset is nearly full. The Recorder's buffers and io::ResultStream's chunks agree
/// on it, so every block is written as whole chunks. At least 1.
inline std::int64_t stream_block_rows(std::int64_t expected, std::int64_t max) {
  if (expected <= max) return expected < 1 ? 1 : expected;
  const std::int64_t blocks = (expected + max - 1) / max;
  return (expected + blocks - 1) / blocks;
}

/// What a stage will produce if it runs to its end (a stage interrupted or diverged produces
/// fewer rows): lets a sink size its datasets and digest them as the blocks arrive.
struct StreamExpectation {
  std::int64_t step_rows{0};    ///< per-step rows (record.rows(episodes · steps))
  std::int64_t sysid_rows{0};   ///< identification rows
  std::int64_t update_rows{0};  ///< kernel updates (an upper bound: the epochs that can end)
};

/// Takes a stage's growing series while the stage runs (io::ResultStream writes them to the
/// result file), so that the record keeps one block of them instead of the whole stage. The
/// Recorder calls begin_stage once, then the block calls in the order of the rows, then end_stage
/// with the record of everything that is not streamed (its streamed series are empty). A call may
/// do I/O and throw (the run then ends with that exception); it must not keep `block`.
class RecordSink {
 public:
  virtual ~RecordSink() = default;
  /// `head` has the stage's names, dt, seed and record level; its buffers are the block buffers.
  virtual void begin_stage(int index, const StageRecord& head, const StreamExpectation& expect) = 0;
  /// Rows [0, count) of `block`'s per-step series (t … cost, the safety series) are the stage's
  /// next `count` rows.
  virtual void steps(const StageRecord& block, std::int64_t count) = 0;
  /// Rows [0, count) of sysid_t, sysid_estimate, sysid_bound and sysid_coverage.
  virtual void identifications(const StageRecord& block, std::int64_t count) = 0;
  /// block.updates[0, count).
  virtual void updates(const StageRecord& block, std::size_t count) = 0;
  /// The stage has ended; `rec` is its record without the streamed series.
  virtual void end_stage(int index, const StageRecord& rec) = 0;
};

struct RunRecord {
  std::string scl_version;
  std::uint64_t seed{0};
  std::string config_name;
  std::string config_yaml;
  std::vector<StageRecord> stages;
  bool complete{true};  ///< false when interrupted
};

}  // namespace scl::experiment
