#pragma once
// Persistence-of-excitation signals and measurement noise (SPEC §3). Every generator draws from
// an Rng it owns, seeded explicitly by the caller.
#include <Eigen/Dense>
#include <memory>
#include <variant>
#include <vector>

#include "common/rng.hpp"

namespace scl::signal {

/// No excitation (evaluation stages).
struct NoExcitation {};

/// Gaussian white noise, per input mean and standard deviation (broadcast if one value).
struct GaussianExcitation {
  std::vector<double> mean{0.0};
  std::vector<double> std{1.0};
};

/// Band-limited multisine: `tones` sinusoids per input with frequencies stratified in
/// [f_lo, f_hi] Hz (one per equal sub-band) and uniform random phases; each tone has amplitude amplitude/sqrt(tones) so
/// the signal's RMS is amplitude/sqrt(2), that of a single sinusoid of that amplitude.
/// f_hi must be below the Nyquist frequency 1/(2 dt).
struct MultisineExcitation {
  std::vector<double> amplitude{1.0};
  double f_lo{0.1};  ///< Hz
  double f_hi{1.0};  ///< Hz
  int tones{10};
};

using ExcitationParams = std::variant<NoExcitation, GaussianExcitation, MultisineExcitation>;

/// Produces e_k for k = 0, 1, ... into a caller buffer. Does not allocate in sample().
class Excitation {
 public:
  virtual ~Excitation() = default;
  virtual void sample(Eigen::Ref<Eigen::VectorXd> e) = 0;
};

/// Builds the generator for `m` inputs with step dt. @throws std::invalid_argument on bad sizes.
std::unique_ptr<Excitation> make_excitation(const ExcitationParams& p, Eigen::Index m, double dt,
                                            std::uint64_t seed);

/// Gaussian measurement noise on the plant-state rows (SPEC §1).
class MeasurementNoise {
 public:
  MeasurementNoise(Eigen::VectorXd mean, Eigen::VectorXd std, std::uint64_t seed)
      : mean_(std::move(mean)), std_(std::move(std)), rng_(seed) {}
  bool active() const { return (std_.array() != 0.0).any() || (mean_.array() != 0.0).any(); }
  /// y = x + ν.
  void apply(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> y) {
    for (Eigen::Index i = 0; i < x.size(); ++i) y(i) = x(i) + mean_(i) + std_(i) * rng_.normal();
  }

 private:
  Eigen::VectorXd mean_;
  Eigen::VectorXd std_;
  Rng rng_;
};

/// Per-input bounds applied to every input the plant receives.
struct Saturation {
  Eigen::VectorXd lower;
  Eigen::VectorXd upper;
  void apply(Eigen::Ref<Eigen::VectorXd> u) const { u = u.cwiseMax(lower).cwiseMin(upper); }
};

/// Expands a per-item list given as one value (broadcast) or exactly `n` values.
/// @throws std::invalid_argument otherwise.
Eigen::VectorXd broadcast(const std::vector<double>& v, Eigen::Index n, const char* what);

}  // namespace scl::signal
