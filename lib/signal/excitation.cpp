#include "signal/excitation.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace scl::signal {

Eigen::VectorXd broadcast(const std::vector<double>& v, Eigen::Index n, const char* what) {
  Eigen::VectorXd out(n);
  if (v.size() == 1) {
    out.setConstant(v[0]);
  } else if (static_cast<Eigen::Index>(v.size()) == n) {
    for (Eigen::Index i = 0; i < n; ++i) out(i) = v[static_cast<std::size_t>(i)];
  } else {
    throw std::invalid_argument(std::string(what) + ": expected 1 or " + std::to_string(n) +
                                " values, got " + std::to_string(v.size()));
  }
  return out;
}

namespace {

class Zero final : public Excitation {
 public:
  void sample(Eigen::Ref<Eigen::VectorXd> e) override { e.setZero(); }
};

class Gaussian final : public Excitation {
 public:
  Gaussian(Eigen::VectorXd mean, Eigen::VectorXd std, std::uint64_t seed)
      : mean_(std::move(mean)), std_(std::move(std)), rng_(seed) {}
  void sample(Eigen::Ref<Eigen::VectorXd> e) override {
    for (Eigen::Index i = 0; i < e.size(); ++i) e(i) = mean_(i) + std_(i) * rng_.normal();
  }

 private:
  Eigen::VectorXd mean_;
  Eigen::VectorXd std_;
  Rng rng_;
};

// Each tone is a rotating phasor advanced by a fixed rotation per step, so sampling costs no
// trigonometric calls: s_k = Im(c · exp(i ω k dt)).
class Multisine final : public Excitation {
 public:
  Multisine(const MultisineExcitation& p, Eigen::Index m, double dt, std::uint64_t seed) {
    const Eigen::VectorXd amp = broadcast(p.amplitude, m, "excitation.amplitude");
    Rng rng(seed);
    const auto tones = static_cast<Eigen::Index>(p.tones);
    re_.resize(m, tones);
    im_.resize(m, tones);
    cos_.resize(m, tones);
    sin_.resize(m, tones);
    for (Eigen::Index i = 0; i < m; ++i) {
      const double a = amp(i) / std::sqrt(static_cast<double>(tones));
      for (Eigen::Index j = 0; j < tones; ++j) {
        // Stratified: tone j in the central half of the j-th of `tones` equal sub-bands, so
        // tones are at least (f_hi - f_lo)/(2 tones) apart and never beat slowly.
        const double width = (p.f_hi - p.f_lo) / static_cast<double>(tones);
        const double f = p.f_lo + width * (static_cast<double>(j) + 0.25 + 0.5 * rng.uniform());
        const double phase = rng.uniform(0.0, 2.0 * M_PI);
        const double w = 2.0 * M_PI * f * dt;
        re_(i, j) = a * std::cos(phase);
        im_(i, j) = a * std::sin(phase);
        cos_(i, j) = std::cos(w);
        sin_(i, j) = std::sin(w);
      }
    }
  }
  void sample(Eigen::Ref<Eigen::VectorXd> e) override {
    e = im_.rowwise().sum();
    // Rotate every phasor by its step angle.
    for (Eigen::Index j = 0; j < re_.cols(); ++j) {
      for (Eigen::Index i = 0; i < re_.rows(); ++i) {
        const double r = re_(i, j) * cos_(i, j) - im_(i, j) * sin_(i, j);
        const double s = re_(i, j) * sin_(i, j) + im_(i, j) * cos_(i, j);
        re_(i, j) = r;
        im_(i, j) = s;
      }
    }
  }

 private:
  Eigen::MatrixXd re_, im_, cos_, sin_;
};

}  // namespace

std::unique_ptr<Excitation> make_excitation(const ExcitationParams& p, Eigen::Index m, double dt,
                                            std::uint64_t seed) {
  if (std::holds_alternative<NoExcitation>(p)) return std::make_unique<Zero>();
  if (const auto* g = std::get_if<GaussianExcitation>(&p)) {
    return std::make_unique<Gaussian>(broadcast(g->mean, m, "excitation.mean"),
                                      broadcast(g->std, m, "excitation.std"), seed);
  }
  const auto& ms = std::get<MultisineExcitation>(p);
  if (!(ms.f_lo > 0.0 && ms.f_hi >= ms.f_lo))
    throw std::invalid_argument("excitation: need 0 < f_lo <= f_hi");
  if (!(ms.f_hi < 0.5 / dt))
    throw std::invalid_argument("excitation: f_hi must be below the Nyquist frequency 1/(2 dt) = " +
                                std::to_string(0.5 / dt) + " Hz");
  if (ms.tones < 1) throw std::invalid_argument("excitation: tones must be >= 1");
  return std::make_unique<Multisine>(ms, m, dt, seed);
}

}  // namespace scl::signal
