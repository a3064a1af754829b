#pragma once
// The safety filter of a stage from its config (SPEC §6): SHERPA, or the pass-through filter.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "agent/lqt_task.hpp"
#include "experiment/environment.hpp"
#include "experiment/spec.hpp"
#include "safety/safety_filter.hpp"

namespace scl::experiment {

struct SafetySetup {
  std::unique_ptr<safety::SafetyFilter> filter;
  std::vector<std::string> restricted_names;  ///< the states its safe set covers (none: empty)
};

/// SHERPA draws from the stream (seed, stage, kSafety).
SafetySetup make_safety_filter(const StageSpec& spec, const agent::LqtTask& task,
                               const Environment& env, std::uint64_t seed, int stage_index);

}  // namespace scl::experiment
