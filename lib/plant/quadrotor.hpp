#pragma once
// Quadrotor linearised at hover (thesis §IV.B, ch. 9; SPEC §2). Inputs u = [f_t τx τy τz]
// (deviations from hover). 12-state x = [φ θ ψ p q r u v w x y z] with the gravity couplings
// u' = -g θ, v' = g φ; the 8-state reduction x = [φ θ ψ p q r w z] used in the article.
#include <Eigen/Dense>

#include "plant/lti.hpp"

namespace scl::plant {

struct QuadrotorParams {
  double Ixx{0.045667};  ///< kg m² (thesis Table 4)
  double Iyy{0.045667};
  double Izz{0.090667};
  double mass{1.60};     ///< kg
  double g{9.80665};     ///< m/s², 12-state model only
  bool reduced{true};    ///< 8-state attitude/altitude model
  // Rotor mapping (Eq. 15), X configuration with arms at ±45°/±135°.
  double arm_length{0.3};          ///< m
  double arm_angle_deg{45.0};
  double b{2.04366e-3};            ///< N/RPM
  double d{2.78893e-4};            ///< N m/RPM
};

/// Continuous model with state names phi theta psi p q r [u v] w [x y] z, inputs f_t tau_x tau_y
/// tau_z.
LtiModel quadrotor(const QuadrotorParams& p);

/// ξ of Eq. 15: [f_t τx τy τz]ᵀ = ξ Ω.
Eigen::Matrix4d rotor_mapping(const QuadrotorParams& p);

/// The same plant driven by rotor speeds: B_Ω = B ξ, inputs Omega1..Omega4.
LtiModel quadrotor_rotor_input(const QuadrotorParams& p);

}  // namespace scl::plant
