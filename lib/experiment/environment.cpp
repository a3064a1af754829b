#include "experiment/environment.hpp"

#include <limits>

#include "common/glob.hpp"
#include "common/overloaded.hpp"
#include "plant/mass_spring_damper.hpp"
#include "plant/quadrotor.hpp"

namespace scl::experiment {

namespace {

signal::Saturation make_saturation(const BoundsSpec& bounds, Eigen::Index m) {
  const double inf = std::numeric_limits<double>::infinity();
  signal::Saturation sat;
  sat.lower = bounds.lower.empty() ? Eigen::VectorXd::Constant(m, -inf)
                                   : signal::broadcast(bounds.lower, m, "bounds.lower");
  sat.upper = bounds.upper.empty() ? Eigen::VectorXd::Constant(m, inf)
                                   : signal::broadcast(bounds.upper, m, "bounds.upper");
  return sat;
}

}  // namespace

plant::LtiModel build_plant(const PlantSpec& spec, double dt) {
  const plant::LtiModel model =
      std::visit(Overloaded{
                     [](const plant::LtiParams& p) { return plant::make_lti(p); },
                     [](const plant::MsdParams& p) { return plant::mass_spring_damper(p); },
                     [](const QuadrotorSpec& q) {
                       return q.rotor_inputs ? plant::quadrotor_rotor_input(q.params)
                                             : plant::quadrotor(q.params);
                     },
                 },
                 spec);
  return plant::discretise(model, dt);
}

Environment::Environment(const StageSpec& spec, std::uint64_t seed, int stage_index)
    : plant_(build_plant(spec.plant, spec.dt)),
      reference_(spec.reference, spec.dt),
      noise_mean_(signal::broadcast(spec.noise.mean, plant_.model().A.rows(), "noise.mean")),
      noise_std_(signal::broadcast(spec.noise.std, plant_.model().A.rows(), "noise.std")),
      noise_(noise_mean_, noise_std_, stream_seed(seed, stage_index, Stream::kMeasurementNoise)),
      saturation_(make_saturation(spec.bounds, plant_.model().B.cols())),
      init_rng_(stream_seed(seed, stage_index, Stream::kInitialState)),
      phase_rng_(stream_seed(seed, stage_index, Stream::kReferencePhase)) {
  const std::vector<std::string>& names = plant_.model().state_names;
  const auto n = static_cast<Eigen::Index>(names.size());
  // Later ranges override earlier ones; states matched by none start at 0.
  initial_lower_ = Eigen::VectorXd::Zero(n);
  initial_upper_ = Eigen::VectorXd::Zero(n);
  for (const auto& range : spec.initial_state)
    for (const auto& pattern : range.states)
      for (Eigen::Index i = 0; i < n; ++i)
        if (glob_match(pattern.c_str(), names[static_cast<std::size_t>(i)].c_str())) {
          initial_lower_(i) = range.lower;
          initial_upper_(i) = range.upper;
        }
  for (const auto& fb : spec.fatal_bounds)
    fatal_.push_back({plant::index_of(names, fb.state), {fb.lower, fb.upper}});
  x0_.resize(n);
  r_.resize(reference_.p());
  r_next_.resize(reference_.p());
}

void Environment::reset(Eigen::Ref<Eigen::VectorXd> y) {
  for (Eigen::Index i = 0; i < x0_.size(); ++i)
    x0_(i) = initial_upper_(i) > initial_lower_(i)
                 ? init_rng_.uniform(initial_lower_(i), initial_upper_(i))
                 : initial_lower_(i);
  plant_.reset(x0_);
  reference_.initial_state(phase_rng_, r_);
  const Eigen::Index n = x0_.size();
  noise_.apply(plant_.state(), y.head(n));
  y.tail(r_.size()) = r_;
}

void Environment::step(const Eigen::Ref<const Eigen::VectorXd>& u,
                       Eigen::Ref<Eigen::VectorXd> y_next) {
  plant_.step(u);
  r_next_.noalias() = reference_.F() * r_;
  r_.swap(r_next_);
  const Eigen::Index n = x0_.size();
  noise_.apply(plant_.state(), y_next.head(n));
  y_next.tail(r_.size()) = r_;
}

bool Environment::in_fatal_set() const {
  for (const auto& [idx, b] : fatal_) {
    const double v = plant_.state()(idx);
    if (v <= b.first || v >= b.second) return true;
  }
  return false;
}

bool Environment::diverged(double limit) const {
  return !plant_.state().allFinite() || plant_.state().cwiseAbs().maxCoeff() > limit;
}

}  // namespace scl::experiment
