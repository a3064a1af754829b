#pragma once
#include <atomic>
#include <functional>
#include <string>

#include "experiment/record.hpp"
#include "experiment/spec.hpp"
#include "experiment/stage_runner.hpp"

namespace scl::experiment {

struct RunOptions {
  spdlog::logger* log{nullptr};
  const std::atomic<bool>* stop{nullptr};
  /// (stage index, steps done, steps total, simulated seconds per step)
  std::function<void(int, std::int64_t, std::int64_t)> progress;
  std::int64_t progress_every{2000};  ///< steps between progress calls
  /// Called after each stage completes (for the per-stage summary line).
  std::function<void(int, const StageRecord&)> on_stage;
  /// Called with true before and false after the periodic model-based backup solve (a DARE of
  /// the identified model every `safety.model_backup_every` steps), the one part of the step
  /// loop that allocates; tests/no_malloc uses it to leave exactly that section out.
  std::function<void(bool)> model_solve;
  /// If set, every stage adds its per-part times to it (StageContext::profile).
  StageProfile* profile{nullptr};
  /// If set, every stage streams its series to it (StageContext::sink), so the run's records
  /// stay one block long whatever its length.
  RecordSink* sink{nullptr};
};

/// Runs every stage of `spec` in order, carrying the kernel from stage to stage.
/// Stops early (record.complete = false) when `stop` is set.
RunRecord run(const RunSpec& spec, const std::string& scl_version, const RunOptions& options = {});

}  // namespace scl::experiment
