#pragma once
// How much of a stage the result file keeps (issue 25; docs/config-reference.md, `record`).
#include <cstdint>

namespace scl::experiment {

/// kFull: every per-step series at every step (the layout of scl < 0.x). kDecimated: the per-step
/// series at steps k with k % every == 0 (and the identifier's rows every record_every · every
/// steps); everything counted (FSS steps, filter modes, updates) stays exact. kSummary: no
/// per-step series: stage metrics, final kernel, gain and model, the update history (t, status,
/// gain_error) without the per-update condition, rank, radius, H and K.
enum class RecordLevel : std::int8_t { kFull, kDecimated, kSummary };

struct RecordSpec {
  RecordLevel level{RecordLevel::kFull};
  std::int64_t every{1};  ///< decimated: keep steps k with k % every == 0; 1 otherwise

  /// Rows of a per-step series for `steps` simulated steps.
  std::int64_t rows(std::int64_t steps) const {
    switch (level) {
      case RecordLevel::kFull: return steps;
      case RecordLevel::kDecimated: return steps <= 0 ? 0 : (steps + every - 1) / every;
      case RecordLevel::kSummary: return 0;
    }
    return steps;
  }
  bool per_update_matrices() const { return level != RecordLevel::kSummary; }
  bool operator==(const RecordSpec& o) const { return level == o.level && every == o.every; }
  bool operator!=(const RecordSpec& o) const { return !(*this == o); }
};

/// "full", "decimated", "summary" (the YAML and attribute spelling).
constexpr const char* to_string(RecordLevel level) {
  switch (level) {
    case RecordLevel::kFull: return "full";
    case RecordLevel::kDecimated: return "decimated";
    case RecordLevel::kSummary: return "summary";
  }
  return "full";
}

}  // namespace scl::experiment
