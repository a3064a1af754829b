#pragma once
// Where the time of a stage goes (scl bench --profile): steady-clock seconds per part of the step
// loop, summed over stages and runs. The stage runner fills it only when StageContext::profile is
// set; its unprofiled loop is a separate instantiation without any clock reads.
#include <cstdint>

#include "safety/safety_filter.hpp"

namespace scl::experiment {

struct StageProfile {
  enum Part : int {
    kSetup,            ///< constructing environment, agent, filter, handoff and recorder
    kEnvironment,      ///< reset, saturation, plant and reference step, divergence check
    kAgentAct,         ///< act() and cost()
    kAgentStatistics,  ///< observe() calls that did not attempt an update
    kAgentUpdate,      ///< observe() calls that attempted one
    kIdentifier,       ///< ModelHandoff::observe, the handoff below included
    kFilter,           ///< observe(), would_approve() and filter() of the safety filter
    kRecorder,         ///< Recorder calls in the loop
    kFinish,           ///< Recorder::finish
    kParts
  };
  double seconds[kParts]{};
  std::int64_t calls[kParts]{};
  std::int64_t steps{0};
  /// Inside kIdentifier: handing each new model to the filter (intersection with the prior,
  /// set_model) and the model gain's DARE.
  double handoff_seconds{0.0};
  std::int64_t handoffs{0}, model_gains{0};
  /// Inside kFilter: search and propagation.
  safety::FilterProfile filter;

  void add(const StageProfile& o) {
    for (int i = 0; i < kParts; ++i) {
      seconds[i] += o.seconds[i];
      calls[i] += o.calls[i];
    }
    steps += o.steps;
    handoff_seconds += o.handoff_seconds;
    handoffs += o.handoffs;
    model_gains += o.model_gains;
    filter.add(o.filter);
  }
};

}  // namespace scl::experiment
