#pragma once
// Runs one curricular stage (SPEC §1): plant → agent → saturation → safety filter → plant,
// learning online along one trajectory, or offline over several episodes with resets that keep
// the kernel. The parts are in their own files: Environment (plant, reference, noise,
// saturation, fatal set), LearningAgent (task, learner, supervisor), the safety filter
// (safety_setup.hpp), ModelHandoff (identifier → interval model, model-based gain) and Recorder
// (the StageRecord and its metrics).
#include <atomic>
#include <cstdint>
#include <functional>

#include "experiment/environment.hpp"
#include "experiment/learning_agent.hpp"
#include "experiment/record.hpp"
#include "experiment/spec.hpp"
#include "experiment/stage_profile.hpp"

namespace spdlog {
class logger;
}

namespace scl::experiment {

struct StageContext {
  std::uint64_t seed{1};
  int stage_index{0};
  const Carry* previous{nullptr};          ///< nullptr for the first stage
  spdlog::logger* log{nullptr};            ///< optional; the caller owns it
  const std::atomic<bool>* stop{nullptr};  ///< set asynchronously to interrupt (e.g. SIGINT)
  /// Called every `progress_every` steps with (steps done, steps total); may be empty.
  std::function<void(std::int64_t, std::int64_t)> progress;
  std::int64_t progress_every{10000};
  /// See RunOptions::model_solve; may be empty.
  std::function<void(bool)> model_solve;
  /// If set, the time of each part of the stage is added to it (scl bench --profile); the loop
  /// then reads the steady clock between parts. nullptr: the loop has no clock reads.
  StageProfile* profile{nullptr};
  /// If set, the stage's growing series go to it in blocks (RecordSink); nullptr: the record
  /// keeps them all.
  RecordSink* sink{nullptr};
};

/// What `rec`, the record of a stage with plant `plant`, hands on to the next stage. `plant` is
/// referenced, not copied.
Carry carry_from(const StageRecord& rec, const PlantSpec& plant);

/// @throws std::invalid_argument for specs the config validation should have caught.
StageRecord run_stage(const StageSpec& spec, const StageContext& ctx);

}  // namespace scl::experiment
