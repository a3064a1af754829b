#pragma once
// What the agent acts on in a stage (SPEC §1 steps 1 and 4): the true plant, the reference
// oscillator, measurement noise on the plant states, input saturation and the fatal set. The
// agent sees only the measured augmented state y = [x + ν; r]; the true x is for the record.
#include <Eigen/Dense>
#include <cstdint>
#include <utility>
#include <vector>

#include "common/rng.hpp"
#include "experiment/spec.hpp"
#include "plant/lti.hpp"
#include "signal/excitation.hpp"
#include "signal/reference.hpp"

namespace scl::experiment {

/// The discrete true plant model of a stage.
plant::LtiModel build_plant(const PlantSpec& spec, double dt);

class Environment {
 public:
  /// Draws from its own streams (seed, stage, kInitialState / kReferencePhase /
  /// kMeasurementNoise). @throws std::invalid_argument for sizes validation should have caught.
  Environment(const StageSpec& spec, std::uint64_t seed, int stage_index);
  Environment(const Environment&) = delete;
  Environment& operator=(const Environment&) = delete;

  /// Starts an episode from a sampled initial state and reference phase; `y` (n + p) receives
  /// the first measurement. Does not allocate.
  void reset(Eigen::Ref<Eigen::VectorXd> y);
  /// Clips `u` to the input bounds. Does not allocate.
  void saturate(Eigen::Ref<Eigen::VectorXd> u) const { saturation_.apply(u); }
  /// x' = A x + B u, r' = F r; `y_next` receives the measurement of (x', r'). `u` must be
  /// saturated already (the filter decides after saturation). Does not allocate.
  void step(const Eigen::Ref<const Eigen::VectorXd>& u, Eigen::Ref<Eigen::VectorXd> y_next);

  /// True plant state and reference state.
  const Eigen::VectorXd& x() const { return plant_.state(); }
  const Eigen::VectorXd& r() const { return r_; }
  /// Whether a true restricted state is on or beyond its fatal bounds (the FSS of SPEC §6).
  bool in_fatal_set() const;
  /// Non-finite state or |x_i| above `limit`.
  bool diverged(double limit) const;

  const plant::LtiModel& model() const { return plant_.model(); }
  const signal::Reference& reference() const { return reference_; }
  const signal::Saturation& saturation() const { return saturation_; }
  const Eigen::VectorXd& noise_mean() const { return noise_mean_; }
  const Eigen::VectorXd& noise_std() const { return noise_std_; }
  /// Per plant state, the range its initial value is drawn from uniformly (equal: fixed).
  const Eigen::VectorXd& initial_lower() const { return initial_lower_; }
  const Eigen::VectorXd& initial_upper() const { return initial_upper_; }

 private:
  plant::Plant plant_;
  signal::Reference reference_;
  Eigen::VectorXd noise_mean_, noise_std_;
  signal::MeasurementNoise noise_;
  signal::Saturation saturation_;
  Eigen::VectorXd initial_lower_, initial_upper_;  ///< per state; equal bounds: fixed
  std::vector<std::pair<Eigen::Index, std::pair<double, double>>> fatal_;  ///< state, (lo, hi)
  Rng init_rng_, phase_rng_;
  Eigen::VectorXd x0_, r_, r_next_;
};

}  // namespace scl::experiment
