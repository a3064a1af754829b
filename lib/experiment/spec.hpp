#pragma once
// Plain, validated description of a run: what lib/config produces from YAML and what the stage
// runner consumes. Defaults live in the member initialisers and are documented in the README's
// config reference.
#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

#include "agent/lqt_task.hpp"
#include "agent/q_learner.hpp"
#include "experiment/record_spec.hpp"
#include "plant/lti.hpp"
#include "plant/mass_spring_damper.hpp"
#include "plant/quadrotor.hpp"
#include "signal/excitation.hpp"
#include "signal/reference.hpp"
#include "sysid/least_squares_identifier.hpp"

namespace scl::experiment {

struct QuadrotorSpec {
  plant::QuadrotorParams params;
  bool rotor_inputs{false};  ///< plant driven by rotor speeds Ω (B_Ω = B ξ)
};

using PlantSpec = std::variant<plant::LtiParams, plant::MsdParams, QuadrotorSpec>;

/// Uniform initial condition for every plant state whose name matches one of `states`
/// (exact names, or glob patterns with '*'). States matched by no range start at 0.
struct InitialRange {
  std::vector<std::string> states;
  double lower{0.0};
  double upper{0.0};
};

struct NoiseSpec {
  std::vector<double> mean{0.0};  ///< one value or one per plant state
  std::vector<double> std{0.0};
};

/// Per plant input (one value broadcast, or one per input). Empty: unbounded.
struct BoundsSpec {
  std::vector<double> lower;
  std::vector<double> upper;
};

struct NoSupervisor {};
/// LQR on the true model over all inputs (thesis Eq. 16); rows of supervisor inputs are used.
struct LqrSupervisor {
  std::vector<double> Q;  ///< diagonal, one per plant state (or one value)
  std::vector<double> R;  ///< diagonal, one per plant input (or one value)
};
/// Fixed gains, one row per supervisor input, columns = plant states then references.
struct GainSupervisor {
  Eigen::MatrixXd K;
};
using SupervisorSpec = std::variant<NoSupervisor, LqrSupervisor, GainSupervisor>;

/// Fatal bounds on restricted states (the FSS of SPEC §6); used for the fss_entries metric and
/// by the safety filter.
struct FatalBound {
  std::string state;
  double lower{0.0};
  double upper{0.0};
};

/// A stated prior interval for plant-model entries that are not carried over (new states and
/// inputs): entries of A (column a state) or B (column an input) whose row state and column
/// signal match one of `rows` / `cols` (names or glob patterns) lie in [lower, upper].
struct PriorBound {
  std::vector<std::string> rows;
  std::vector<std::string> cols;
  double lower{0.0};
  double upper{0.0};
};

/// Carry-over of the identified model into the next stage (scl extension, issue 17): the
/// previous stage's final interval model, by signal name, is this stage's prior from step 0,
/// and each least-squares solve is intersected with it (both are taken to contain the plant).
struct CarrySpec {
  bool enabled{false};
  /// Absolute half-width added to every carried entry of A and B: the plant may change between
  /// stages (e.g. a mass inserted changes every entry of the ZOH model at O(dt²)).
  double margin{0.01};
  /// Entries matched by no `bounds` rule and not carried: A ∈ I ± new_radius, B ∈ 0 ± new_radius.
  double new_radius{1.0};
  std::vector<PriorBound> bounds;  ///< later rules override earlier ones
};

/// Online identification of [A B] and F (SPEC §5). Runs whenever a safety filter needs it, or
/// on its own when enabled.
struct SysidSpec {
  bool enabled{false};
  sysid::IdentifierOptions options;
  int record_every{10};  ///< steps between recorded estimates
  CarrySpec carry;
};

/// Closeness (ergodicity) states and their δ (SPEC §6), by name or glob pattern.
struct ClosenessRange {
  std::vector<std::string> states;
  double delta{0.2};
};

enum class LastResortSpec { kBackupGain, kZeroInput, kPassThrough, kModelGain, kHeldPolicy };
enum class SetsSpec { kInterval, kZonotope };
enum class ClosenessSearchSpec { kCell, kNeighbours };

/// SHERPA (SPEC §6; thesis Table 8.2 defaults).
struct SherpaSpec {
  std::vector<std::string> restricted;       ///< RSS; each needs a fatal bound
  std::vector<double> sensor_reach{0.1};     ///< one or per restricted state
  std::vector<ClosenessRange> closeness;
  int h_min{16};
  int h_max{21};
  int backup_tries{10};
  int action_tries{10};
  int max_backups{10};
  double perturbation{0.15};
  double random_probability{0.1};
  bool keep_excitation{false};
  double excitation_sigmas{3.0};  ///< excitation interval = mean ± this · std (Gaussian PE)
  bool noise_in_initial{true};
  double noise_sigmas{3.0};       ///< initial interval = measurement ± this · noise std
  bool include_supervisor{true};
  /// scl extension (not in the thesis): a model-based backup candidate, the certainty-equivalent
  /// LQT gain of the identified model's midpoint (same Q, R, γ as the agent's task), recomputed
  /// every `model_backup_every` steps while a model exists. It is the second candidate tried,
  /// after the agent's gain; like every candidate it is used only when the interval projection
  /// certifies it.
  bool model_backup{false};
  int model_backup_every{50};
  LastResortSpec last_resort{LastResortSpec::kBackupGain};
  bool excite_last_resort{false};
  /// scl option: in a run of last-resort steps, search every this many steps (1: every step).
  int last_resort_search_every{1};
  /// scl option (issue 17): the backup projections' sets, boxes or zonotopes of this order.
  SetsSpec sets{SetsSpec::kInterval};
  int zonotope_order{2};
  /// scl option (issue 17): closeness searches the neighbouring δ-cells too (exact).
  ClosenessSearchSpec closeness_search{ClosenessSearchSpec::kCell};
};
struct NoSafety {};
using SafetySpec = std::variant<NoSafety, SherpaSpec>;

enum class NewEntries { kIdentity, kZero };

enum class HoldSpec { kNone, kNewInputs, kPolicy };
/// `agent.initial_policy` (docs/config-reference.md): a stated start for a stage's kernel, e.g. a
/// stabilising gain so that policy iteration or online learning on an unstable plant starts
/// safely. It wins over the kernel transferred from the previous stage: a stage with an initial
/// policy starts from it, and `transfer` does not apply to its kernel.
struct NoInitialPolicy {};
/// u_a = −K [x; r]: rows named by agent inputs, columns by plant or reference states (signals
/// not named have gain 0). The kernel is agent::kernel_of_gain(K, R).
struct InitialGain {
  std::vector<std::string> inputs;  ///< rows; every agent input at most once
  std::vector<std::string> states;  ///< columns; plant and reference states at most once
  Eigen::MatrixXd K;
};
/// H over named kernel signals (plant states, reference states, agent inputs; every agent input
/// included); entries of signals not named start from `initial_kernel` (identity or zero).
struct InitialKernel {
  std::vector<std::string> signals;
  Eigen::MatrixXd H;
};
/// The discounted LQT optimum of a stated prior model (A, B in the plant's state and input
/// order; continuous, discretised with the stage's dt, or discrete): its kernel H and gain.
struct PriorModelPolicy {
  Eigen::MatrixXd A, B;
  bool discrete{false};
};
using InitialPolicySpec = std::variant<NoInitialPolicy, InitialGain, InitialKernel, PriorModelPolicy>;

/// How a stage's initial kernel is formed from the previous stage's (SPEC §7).
struct TransferSpec {
  bool enabled{true};                    ///< false: start from H0 regardless of the previous stage
  NewEntries new_entries{NewEntries::kIdentity};
  bool new_inputs_from_supervisor{false};
  /// Map a force/torque kernel (inputs f_t tau_x tau_y tau_z) onto rotor speeds Omega1..4 of a
  /// rotor-input quadrotor by the exact congruence H_Ω = diag(I, ξ)ᵀ H diag(I, ξ), which gives
  /// K_Ω = ξ⁻¹ K (thesis Eq. 14; the authors' H_uu-only mapping is not exact).
  bool map_rotor_speeds{false};
  /// scl option (issue 17): the agent's inputs keep a known policy until the safety filter would
  /// approve the agent's own action (checked every step, and again after every accepted kernel
  /// update); the agent learns from the held policy's excited data meanwhile (off-policy).
  /// kNewInputs: inputs the previous stage's supervisor drove keep its gain row; kPolicy: also
  /// the inputs the previous agent drove keep its final gain row. Without a safety filter the
  /// inputs are never handed over.
  HoldSpec hold{HoldSpec::kNone};
};

struct StageSpec {
  std::string name;
  double dt{0.01};        ///< s
  double duration{50.0};  ///< s, per episode
  int episodes{1};        ///< > 1: offline learning, the plant reset each episode, H kept
  double rmse_after{0.0}; ///< s; tracking RMSE counts steps from this time of each episode on
  /// A true plant state with |x_i| above this (or not finite) ends the stage as diverged.
  double divergence_limit{1e6};
  PlantSpec plant;
  signal::ReferenceParams reference;
  agent::TaskParams task;
  agent::LearnerOptions learner;
  signal::ExcitationParams excitation{signal::GaussianExcitation{}};
  NoiseSpec noise;
  BoundsSpec bounds;
  std::vector<InitialRange> initial_state;
  SupervisorSpec supervisor;
  std::vector<FatalBound> fatal_bounds;
  TransferSpec transfer;
  SysidSpec sysid;
  SafetySpec safety;
  NewEntries initial_kernel{NewEntries::kIdentity};  ///< H0 = I or 0 (first stage, or no transfer)
  InitialPolicySpec initial_policy;  ///< a stated start; wins over the transferred kernel
  RecordSpec record;  ///< what the result file keeps of the stage (`record:`)
  /// Steps per episode.
  std::int64_t steps() const { return static_cast<std::int64_t>(duration / dt + 0.5); }
};

struct RunSpec {
  std::string name;          ///< config name (file stem unless given)
  std::string source;        ///< file the config came from ("" for built-in)
  std::string resolved_yaml; ///< the resolved configuration, written into every result
  std::uint64_t seed{1};
  std::vector<StageSpec> stages;
};

}  // namespace scl::experiment
