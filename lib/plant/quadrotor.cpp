#include "plant/quadrotor.hpp"

#include <cmath>
#include <stdexcept>

namespace scl::plant {

LtiModel quadrotor(const QuadrotorParams& p) {
  if (!(p.Ixx > 0 && p.Iyy > 0 && p.Izz > 0 && p.mass > 0))
    throw std::invalid_argument("quadrotor: inertias and mass must be positive");
  LtiParams lp;
  lp.input_names = {"f_t", "tau_x", "tau_y", "tau_z"};
  if (p.reduced) {
    lp.state_names = {"phi", "theta", "psi", "p", "q", "r", "w", "z"};
  } else {
    lp.state_names = {"phi", "theta", "psi", "p", "q", "r", "u", "v", "w", "x", "y", "z"};
  }
  const auto n = static_cast<Eigen::Index>(lp.state_names.size());
  lp.A = Eigen::MatrixXd::Zero(n, n);
  lp.B = Eigen::MatrixXd::Zero(n, 4);
  auto at = [&](const char* s) { return index_of(lp.state_names, s); };
  lp.A(at("phi"), at("p")) = 1.0;
  lp.A(at("theta"), at("q")) = 1.0;
  lp.A(at("psi"), at("r")) = 1.0;
  lp.A(at("z"), at("w")) = 1.0;
  lp.B(at("p"), 1) = 1.0 / p.Ixx;
  lp.B(at("q"), 2) = 1.0 / p.Iyy;
  lp.B(at("r"), 3) = 1.0 / p.Izz;
  lp.B(at("w"), 0) = -1.0 / p.mass;
  if (!p.reduced) {
    lp.A(at("u"), at("theta")) = -p.g;
    lp.A(at("v"), at("phi")) = p.g;
    lp.A(at("x"), at("u")) = 1.0;
    lp.A(at("y"), at("v")) = 1.0;
  }
  return make_lti(lp);
}

Eigen::Matrix4d rotor_mapping(const QuadrotorParams& p) {
  const double a = p.arm_angle_deg * M_PI / 180.0;
  const double lx = p.arm_length * std::cos(a);
  const double ly = p.arm_length * std::sin(a);
  const double b = p.b;
  const double d = p.d;
  Eigen::Matrix4d xi;
  xi << b, b, b, b,                       //
      -b * ly, -b * ly, b * ly, b * ly,   //
      b * lx, -b * lx, -b * lx, b * lx,   //
      d, -d, d, -d;
  return xi;
}

LtiModel quadrotor_rotor_input(const QuadrotorParams& p) {
  LtiModel m = quadrotor(p);
  m.B = m.B * rotor_mapping(p);
  m.input_names = {"Omega1", "Omega2", "Omega3", "Omega4"};
  return m;
}

}  // namespace scl::plant
