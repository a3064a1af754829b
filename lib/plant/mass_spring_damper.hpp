#pragma once
// Cascaded N-mass-spring-damper (thesis App. B): mass 1 on the wall via (k1, c1), mass i on
// mass i-1 via (k_i, c_i), one force input per mass. State x = [x_1..x_N, v_1..v_N], named
// "<mass>.x" and "<mass>.v"; inputs "<mass>.f". Masses keep their names when others are inserted
// at the wall, which is what makes semantic kernel transfer work.
#include <string>
#include <vector>

#include "plant/lti.hpp"

namespace scl::plant {

struct Mass {
  std::string name;
  double m{1.0};  ///< kg
  double k{1.0};  ///< N/m, spring to the previous mass (or the wall)
  double c{1.0};  ///< N s/m, damper to the previous mass (or the wall)
};

struct MsdParams {
  std::vector<Mass> masses;  ///< ordered from the wall outwards
};

/// Continuous-time model. @throws std::invalid_argument for no masses, m <= 0, duplicate names.
LtiModel mass_spring_damper(const MsdParams& p);

}  // namespace scl::plant
