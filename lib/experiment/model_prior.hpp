#pragma once
// The prior interval model of a stage (sysid.carry, scl extension for issue 17): what the
// previous stage identified carries over by signal name, so the safety filter has a model from
// the stage's first step instead of waiting sample_factor·(p² + n(n+m)) samples.
//  - A, B entries whose row state and column signal (state or input) both existed in the
//    previous stage: the previous final interval, widened by `margin` (the plant may change
//    between stages: inserting a mass changes every entry of the ZOH model at O(dt²)).
//  - other entries: the last matching `bounds` rule, else I ± new_radius (A), 0 ± new_radius (B).
//  - F: the stage's own reference generator, exactly (the reference is the designer's signal;
//    SPEC §1 measures it without noise).
// Each least-squares solve of the stage is then intersected with the prior entry by entry. Both
// are taken to contain the true plant, so their intersection does too; an entry where they are
// disjoint shows that one of them does not, and takes the data's interval (counted).
#include <Eigen/Dense>
#include <string>
#include <vector>

#include "experiment/spec.hpp"
#include "sysid/uncertain_model.hpp"

namespace scl::experiment {

/// The prior of a stage with plant states `states`, inputs `inputs` and reference generator F,
/// from `previous` (an invalid model: nothing carried) with its names. Allocates.
sysid::UncertainModel carried_prior(const CarrySpec& spec, const sysid::UncertainModel& previous,
                                    const std::vector<std::string>& previous_states,
                                    const std::vector<std::string>& previous_inputs,
                                    const std::vector<std::string>& states,
                                    const std::vector<std::string>& inputs,
                                    const Eigen::MatrixXd& F);

/// out = prior ∩ data entrywise on A and B, outward rounded, and the prior's (exact) F; out must
/// have the sizes of both and is valid as data. A, B entries with disjoint intervals take data's;
/// returns their number. Does not allocate.
int intersect(const sysid::UncertainModel& prior, const sysid::UncertainModel& data,
              sysid::UncertainModel& out);

/// The prior's A and B intervals as outward-rounded ends [next_down(c − r), next_up(c + r)]: what
/// intersect() computes of the prior at every solve, although a stage's prior does not change
/// (the handoff intersects at every new model, i.e. nearly every step). Allocates.
struct PriorEnds {
  Eigen::MatrixXd A_lo, A_hi, B_lo, B_hi;
};
PriorEnds prior_ends(const sysid::UncertainModel& prior);

/// intersect(prior, data, out) with `ends` = prior_ends(prior): the same results, bit for bit.
/// Does not allocate.
int intersect(const sysid::UncertainModel& prior, const PriorEnds& ends,
              const sysid::UncertainModel& data, sysid::UncertainModel& out);

}  // namespace scl::experiment
