#pragma once
// Sinusoidal references as harmonic oscillators (SPEC §3): each sinusoid of amplitude a, angular
// frequency ω and phase φ has state [a sin(ωt+φ), aω cos(ωt+φ)], F_c = [[0, 1], [−ω², 0]],
// F_d = expm(F_c dt). Several sinusoids stack block-diagonally. The two states of sinusoid
// "<name>" are named "<name>" and "<name>.rate".
#include <Eigen/Dense>
#include <string>
#include <vector>

#include "common/rng.hpp"

namespace scl::signal {

struct Sinusoid {
  std::string name;
  double amplitude{0.1};
  double omega{1.0};        ///< rad/s (configs may give Hz; the loader converts)
  double phase_lo{0.0};     ///< rad; the phase is drawn uniformly in [phase_lo, phase_hi]
  double phase_hi{0.0};
};

struct ReferenceParams {
  std::vector<Sinusoid> sinusoids;
};

class Reference {
 public:
  Reference(const ReferenceParams& p, double dt);
  Eigen::Index p() const { return F_.rows(); }
  const Eigen::MatrixXd& F() const { return F_; }
  const std::vector<std::string>& names() const { return names_; }
  /// Initial oscillator state with phases drawn from `rng` (fixed phases use no randomness).
  Eigen::VectorXd initial_state(Rng& rng) const;
  /// The same into `r` (size p()); does not allocate.
  void initial_state(Rng& rng, Eigen::Ref<Eigen::VectorXd> r) const;

 private:
  ReferenceParams params_;
  Eigen::MatrixXd F_;
  std::vector<std::string> names_;
};

}  // namespace scl::signal
