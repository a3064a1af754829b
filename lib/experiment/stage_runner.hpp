#pragma once
// Runs one curricular stage (SPEC §1): plant → agent → saturation → plant, learning online
// along one trajectory, or offline over several episodes with resets that keep the kernel.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "experiment/record.hpp"
#include "experiment/spec.hpp"

namespace spdlog {
class logger;
}

namespace scl::experiment {

/// What a stage inherits from the previous one.
struct Carry {
  Eigen::MatrixXd H;                     ///< final kernel of the previous stage
  std::vector<std::string> kernel_names; ///< its signal names
  Eigen::MatrixXd supervisor_K;          ///< the previous stage's supervisor gain
  std::vector<std::string> supervisor_input_names;
  std::vector<std::string> X_names;      ///< columns of supervisor_K
  const PlantSpec* plant{nullptr};       ///< the previous stage's plant
};

/// The initial kernel of a stage from the previous one (SPEC §7), recorded in `rec`.
Eigen::MatrixXd transferred_kernel(const TransferSpec& spec, const Carry& previous,
                                   const std::vector<std::string>& kernel_names,
                                   const std::vector<std::string>& agent_input_names,
                                   StageRecord* rec);

struct StageContext {
  std::uint64_t seed{1};
  int stage_index{0};
  const Carry* previous{nullptr};        ///< nullptr for the first stage
  spdlog::logger* log{nullptr};          ///< optional; the caller owns it
  const std::atomic<bool>* stop{nullptr};  ///< set asynchronously to interrupt (e.g. SIGINT)
  /// Called every `progress_every` steps with (steps done, steps total); may be empty.
  std::function<void(std::int64_t, std::int64_t)> progress;
  std::int64_t progress_every{10000};
  double divergence_limit{1e6};          ///< |x_i| above this ends the stage as diverged
  /// See RunOptions::model_solve; may be empty.
  std::function<void(bool)> model_solve;
};

/// The discrete true plant model of a stage.
plant::LtiModel build_plant(const PlantSpec& spec, double dt);

/// @throws std::invalid_argument for specs the config validation should have caught.
StageRecord run_stage(const StageSpec& spec, const StageContext& ctx);

/// Supervisor gain (m_s x (n+p)) of a stage; problems are appended to `note`.
Eigen::MatrixXd supervisor_gain(const SupervisorSpec& spec, const agent::LqtTask& task,
                                std::string* note);

/// Relative gain error ‖K − K*‖_F / ‖K*‖_F (∞ when K* is unavailable).
double gain_error(const Eigen::MatrixXd& K, const Eigen::MatrixXd& K_star);

}  // namespace scl::experiment
