#include "signal/reference.hpp"

#include <cmath>
#include <stdexcept>

#include "linalg/zoh.hpp"

namespace scl::signal {

Reference::Reference(const ReferenceParams& p, double dt) : params_(p) {
  const auto s = static_cast<Eigen::Index>(p.sinusoids.size());
  F_ = Eigen::MatrixXd::Zero(2 * s, 2 * s);
  for (Eigen::Index i = 0; i < s; ++i) {
    const Sinusoid& si = p.sinusoids[i];
    Eigen::MatrixXd Fc(2, 2);
    Fc << 0.0, 1.0, -si.omega * si.omega, 0.0;
    F_.block(2 * i, 2 * i, 2, 2) = linalg::expm(Fc * dt);
    names_.push_back(si.name);
    names_.push_back(si.name + ".rate");
  }
}

Eigen::VectorXd Reference::initial_state(Rng& rng) const {
  Eigen::VectorXd r(p());
  initial_state(rng, r);
  return r;
}

void Reference::initial_state(Rng& rng, Eigen::Ref<Eigen::VectorXd> r) const {
  if (r.size() != p()) throw std::invalid_argument("Reference::initial_state: r has the wrong size");
  for (std::size_t i = 0; i < params_.sinusoids.size(); ++i) {
    const Sinusoid& si = params_.sinusoids[i];
    const double phase =
        si.phase_hi > si.phase_lo ? rng.uniform(si.phase_lo, si.phase_hi) : si.phase_lo;
    r(2 * i) = si.amplitude * std::sin(phase);
    r(2 * i + 1) = si.amplitude * si.omega * std::cos(phase);
  }
}

}  // namespace scl::signal
