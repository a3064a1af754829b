#include "plant/mass_spring_damper.hpp"

#include <stdexcept>

namespace scl::plant {

LtiModel mass_spring_damper(const MsdParams& p) {
  const auto N = static_cast<Eigen::Index>(p.masses.size());
  if (N == 0) throw std::invalid_argument("mass_spring_damper: at least one mass is needed");
  LtiParams lp;
  lp.A = Eigen::MatrixXd::Zero(2 * N, 2 * N);
  lp.B = Eigen::MatrixXd::Zero(2 * N, N);
  for (Eigen::Index i = 0; i < N; ++i) {
    const Mass& mi = p.masses[i];
    if (!(mi.m > 0.0)) throw std::invalid_argument("mass " + mi.name + ": m must be positive");
    lp.A(i, N + i) = 1.0;  // x_i' = v_i
    const Eigen::Index a = N + i;
    // Link i (to the wall or mass i-1): -k_i (x_i - x_{i-1}) - c_i (v_i - v_{i-1}).
    lp.A(a, i) -= mi.k / mi.m;
    lp.A(a, N + i) -= mi.c / mi.m;
    if (i > 0) {
      lp.A(a, i - 1) += mi.k / mi.m;
      lp.A(a, N + i - 1) += mi.c / mi.m;
    }
    // Link i+1 (to mass i+1): +k_{i+1} (x_{i+1} - x_i) + c_{i+1} (v_{i+1} - v_i).
    if (i + 1 < N) {
      const Mass& mn = p.masses[i + 1];
      lp.A(a, i + 1) += mn.k / mi.m;
      lp.A(a, i) -= mn.k / mi.m;
      lp.A(a, N + i + 1) += mn.c / mi.m;
      lp.A(a, N + i) -= mn.c / mi.m;
    }
    lp.B(a, i) = 1.0 / mi.m;
  }
  for (const auto& mi : p.masses) lp.state_names.push_back(mi.name + ".x");
  for (const auto& mi : p.masses) lp.state_names.push_back(mi.name + ".v");
  for (const auto& mi : p.masses) lp.input_names.push_back(mi.name + ".f");
  return make_lti(lp);
}

}  // namespace scl::plant
