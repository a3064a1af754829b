// Signals (SPEC §3): reference oscillators, excitation (Gaussian, band-limited multisine),
// measurement noise and saturation.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <stdexcept>
#include <vector>

#include "common/rng.hpp"
#include "signal/excitation.hpp"
#include "signal/reference.hpp"

using scl::Rng;
using scl::signal::GaussianExcitation;
using scl::signal::MultisineExcitation;
using scl::signal::Reference;
using scl::signal::ReferenceParams;
using scl::signal::Sinusoid;

namespace {

// Oscillator propagation: 1000 products with an orthogonal-like 2x2 matrix accumulate about
// 1000 · eps relative error; 1e-9 (the brief) is far above that and far below any modelling error.
constexpr double kOscillatorTol = 1e-9;
// Sample statistics over N draws: 5 standard errors (σ/√N for the mean, σ/√(2N) for the std of
// a Gaussian). The streams are seeded, so this never flakes; a 5σ bound still means a genuine
// bias of that size would be caught.
constexpr int kSamples = 100000;
constexpr double kSigmas = 5.0;
// Multisine RMS: amplitude/√2 holds in expectation over the random phases. One realisation's
// mean square over a window T also has cross terms (2/tones)·⟨cos(2π(f_i − f_j)t + Δφ)⟩ per
// pair of tones, of size ≲ min(1, 1/(π |f_i − f_j| T)) each: with frequencies drawn uniformly, two
// tones sometimes nearly coincide and beat for longer than any stage (seed 2024 below has tones
// at 1.66011 and 1.66048 Hz, RMS 3.8 % high over 655 s). Over 1000 seeds, 10 tones in a 1.5 Hz
// band and T = 82 s, the mean square ratio had std 0.06–0.08 and stayed within [0.77, 1.37].
constexpr double kRmsSingleRelTol = 0.25;  // one realisation: RMS ratio within [0.75, 1.25]
constexpr int kRmsSeeds = 200;             // ensemble for the expectation
constexpr int kRmsEnsembleSamples = 1 << 13;  // 82 s at dt = 0.01, a stage's length
// Fraction of the (Hann-windowed) spectral energy allowed outside [f_lo − guard, f_hi + guard]:
// Hann leakage 30+ bins from a tone is below −100 dB, so a band-limited signal is far below this.
constexpr double kOutOfBandFraction = 1e-6;
constexpr double kGuardHz = 0.05;  // ≈ 33 DFT bins at N = 65536, dt = 0.01

// In-place radix-2 FFT (a DFT in O(N log N)); N must be a power of two.
void fft(std::vector<std::complex<double>>& a) {
  const std::size_t n = a.size();
  for (std::size_t i = 1, j = 0; i < n; ++i) {
    std::size_t bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) std::swap(a[i], a[j]);
  }
  for (std::size_t len = 2; len <= n; len <<= 1) {
    const double ang = -2.0 * M_PI / static_cast<double>(len);
    for (std::size_t i = 0; i < n; i += len) {
      for (std::size_t k = 0; k < len / 2; ++k) {
        const std::complex<double> w = std::polar(1.0, ang * static_cast<double>(k));
        const std::complex<double> u = a[i + k];
        const std::complex<double> v = a[i + k + len / 2] * w;
        a[i + k] = u + v;
        a[i + k + len / 2] = u - v;
      }
    }
  }
}

std::vector<Eigen::VectorXd> draw(scl::signal::Excitation& e, Eigen::Index m, int n) {
  std::vector<Eigen::VectorXd> out;
  Eigen::VectorXd buf(m);
  for (int k = 0; k < n; ++k) {
    e.sample(buf);
    out.push_back(buf);
  }
  return out;
}

}  // namespace

TEST_CASE("the FFT used below is a DFT", "[signal]") {
  std::vector<std::complex<double>> x(16);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = {std::sin(0.7 * i) + 0.1 * i, std::cos(1.3 * i)};
  std::vector<std::complex<double>> X = x;
  fft(X);
  for (std::size_t k = 0; k < x.size(); ++k) {
    std::complex<double> s = 0;
    for (std::size_t t = 0; t < x.size(); ++t)
      s += x[t] * std::polar(1.0, -2.0 * M_PI * static_cast<double>(k * t) / 16.0);
    CHECK(std::abs(X[k] - s) <= 1e-12);
  }
}

TEST_CASE("reference oscillator follows a sin(wt+phi), a w cos(wt+phi)", "[signal][reference]") {
  const double a = 0.3, w = 2.5, phi = 0.4, dt = 0.01;
  ReferenceParams p;
  p.sinusoids.push_back(Sinusoid{"ref", a, w, phi, phi});
  const Reference ref(p, dt);
  REQUIRE(ref.p() == 2);
  CHECK(ref.names() == std::vector<std::string>{"ref", "ref.rate"});
  Rng rng(7);
  Eigen::VectorXd r = ref.initial_state(rng);
  double max_err = 0.0;
  for (int k = 0; k <= 1000; ++k) {
    const double t = k * dt;
    max_err = std::max(max_err, std::abs(r(0) - a * std::sin(w * t + phi)));
    max_err = std::max(max_err, std::abs(r(1) - a * w * std::cos(w * t + phi)));
    r = ref.F() * r;
  }
  INFO("max deviation over 1000 steps: " << max_err);
  CHECK(max_err <= kOscillatorTol);

  // A fixed phase consumes no randomness.
  Rng fresh(7);
  CHECK(rng.next_u64() == fresh.next_u64());
}

TEST_CASE("several sinusoids stack block-diagonally", "[signal][reference]") {
  ReferenceParams p;
  p.sinusoids.push_back(Sinusoid{"a", 0.1, 1.0, 0.0, 0.0});
  p.sinusoids.push_back(Sinusoid{"b", 2.0, 7.0, 1.0, 1.0});
  const double dt = 0.02;
  const Reference ref(p, dt);
  REQUIRE(ref.p() == 4);
  CHECK(ref.names() == std::vector<std::string>{"a", "a.rate", "b", "b.rate"});
  CHECK(ref.F().topRightCorner(2, 2).isZero(0.0));
  CHECK(ref.F().bottomLeftCorner(2, 2).isZero(0.0));
  // Each block is expm([[0, 1], [−ω², 0]] dt) in closed form.
  for (int i = 0; i < 2; ++i) {
    const double w = p.sinusoids[i].omega;
    Eigen::Matrix2d E;
    E << std::cos(w * dt), std::sin(w * dt) / w, -w * std::sin(w * dt), std::cos(w * dt);
    CHECK((ref.F().block(2 * i, 2 * i, 2, 2) - E).norm() <= 1e-14);
  }
  Rng rng(1);
  Eigen::VectorXd r = ref.initial_state(rng);
  for (int k = 0; k < 500; ++k) r = ref.F() * r;
  const double t = 500 * dt;
  CHECK(std::abs(r(2) - 2.0 * std::sin(7.0 * t + 1.0)) <= kOscillatorTol);
  CHECK(std::abs(r(3) - 14.0 * std::cos(7.0 * t + 1.0)) <= kOscillatorTol);
}

TEST_CASE("random reference phases are drawn uniformly within their range", "[signal][reference]") {
  const double a = 0.1, w = 2.0, lo = 0.5, hi = 1.5;
  ReferenceParams p;
  p.sinusoids.push_back(Sinusoid{"ref", a, w, lo, hi});
  const Reference ref(p, 0.01);
  Rng rng(scl::stream_seed(42, 0, scl::Stream::kReferencePhase));
  const int draws = 2000;
  double min_phi = 1e9, max_phi = -1e9, sum = 0.0;
  for (int i = 0; i < draws; ++i) {
    const Eigen::VectorXd r = ref.initial_state(rng);
    // r = [a sin φ, a ω cos φ] with a consistent amplitude.
    CHECK(std::hypot(r(0) / a, r(1) / (a * w)) == Approx(1.0).epsilon(1e-14));
    const double phi = std::atan2(r(0) / a, r(1) / (a * w));
    min_phi = std::min(min_phi, phi);
    max_phi = std::max(max_phi, phi);
    sum += phi;
  }
  CHECK(min_phi >= lo - 1e-12);
  CHECK(max_phi <= hi + 1e-12);
  // Uniform on [lo, hi]: the extremes of 2000 draws lie within ~5/2000 of the ends, and the mean
  // within 5 standard errors ((hi − lo)/√12/√N).
  CHECK(min_phi - lo <= 5.0 * (hi - lo) / draws);
  CHECK(hi - max_phi <= 5.0 * (hi - lo) / draws);
  CHECK(std::abs(sum / draws - 0.5 * (lo + hi)) <= kSigmas * (hi - lo) / std::sqrt(12.0 * draws));
}

TEST_CASE("Gaussian excitation has the configured mean and standard deviation", "[signal][pe]") {
  GaussianExcitation g;
  g.mean = {0.5, -1.0, 0.0};
  g.std = {2.0, 0.1, 1.5};
  auto e = scl::signal::make_excitation(g, 3, 0.01, 1234);
  const auto s = draw(*e, 3, kSamples);
  for (Eigen::Index i = 0; i < 3; ++i) {
    double sum = 0.0, sq = 0.0;
    for (const auto& v : s) sum += v(i);
    const double mean = sum / kSamples;
    for (const auto& v : s) sq += (v(i) - mean) * (v(i) - mean);
    const double sd = std::sqrt(sq / (kSamples - 1));
    const double sigma = g.std[static_cast<std::size_t>(i)];
    INFO("input " << i << ": mean " << mean << ", std " << sd);
    CHECK(std::abs(mean - g.mean[static_cast<std::size_t>(i)]) <=
          kSigmas * sigma / std::sqrt(kSamples));
    CHECK(std::abs(sd - sigma) <= kSigmas * sigma / std::sqrt(2.0 * kSamples));
  }
  // White: lag-1 autocorrelation of input 0 within 5/√N of zero.
  double num = 0.0, den = 0.0;
  for (int k = 0; k + 1 < kSamples; ++k) {
    num += (s[k](0) - 0.5) * (s[k + 1](0) - 0.5);
    den += (s[k](0) - 0.5) * (s[k](0) - 0.5);
  }
  CHECK(std::abs(num / den) <= kSigmas / std::sqrt(kSamples));
}

TEST_CASE("excitation is reproducible from its seed", "[signal][pe]") {
  const std::vector<scl::signal::ExcitationParams> kinds = {
      GaussianExcitation{{0.0}, {1.5}}, MultisineExcitation{{1.0}, 0.2, 3.0, 8}};
  for (const auto& kind : kinds) {
    auto a = scl::signal::make_excitation(kind, 2, 0.01, 99);
    auto b = scl::signal::make_excitation(kind, 2, 0.01, 99);
    auto c = scl::signal::make_excitation(kind, 2, 0.01, 100);
    const auto sa = draw(*a, 2, 1000), sb = draw(*b, 2, 1000), sc = draw(*c, 2, 1000);
    bool same = true, differs = false;
    for (std::size_t k = 0; k < sa.size(); ++k) {
      same = same && (sa[k].array() == sb[k].array()).all();
      differs = differs || (sa[k].array() != sc[k].array()).any();
    }
    CHECK(same);
    CHECK(differs);
    // Inputs are independent streams within one generator.
    bool rows_differ = false;
    for (const auto& v : sa) rows_differ = rows_differ || v(0) != v(1);
    CHECK(rows_differ);
  }
}

TEST_CASE("no excitation is identically zero", "[signal][pe]") {
  auto e = scl::signal::make_excitation(scl::signal::NoExcitation{}, 3, 0.01, 1);
  Eigen::VectorXd buf = Eigen::VectorXd::Constant(3, 7.0);
  for (int k = 0; k < 10; ++k) {
    e->sample(buf);
    CHECK(buf.isZero(0.0));
  }
}

TEST_CASE("multisine: RMS near amplitude/sqrt 2 and no energy outside [f_lo, f_hi]",
          "[signal][pe]") {
  struct Band {
    double f_lo, f_hi;
  };
  const double dt = 0.01;  // Nyquist 50 Hz
  const std::size_t N = 1u << 16;
  for (const Band band : {Band{0.5, 2.0}, Band{20.0, 45.0}}) {
    MultisineExcitation ms;
    ms.amplitude = {2.0, 0.5};
    ms.f_lo = band.f_lo;
    ms.f_hi = band.f_hi;
    ms.tones = 10;
    auto e = scl::signal::make_excitation(ms, 2, dt, 2024);
    const auto s = draw(*e, 2, static_cast<int>(N));
    for (Eigen::Index i = 0; i < 2; ++i) {
      const double amp = ms.amplitude[static_cast<std::size_t>(i)];
      INFO("band [" << band.f_lo << ", " << band.f_hi << "] Hz, input " << i);
      double sq = 0.0;
      std::vector<std::complex<double>> x(N);
      for (std::size_t k = 0; k < N; ++k) {
        sq += s[k](i) * s[k](i);
        const double hann = 0.5 - 0.5 * std::cos(2.0 * M_PI * static_cast<double>(k) / N);
        x[k] = hann * s[k](i);
      }
      const double rms = std::sqrt(sq / N);
      CHECK(rms == Approx(amp / std::sqrt(2.0)).epsilon(kRmsSingleRelTol));

      fft(x);
      double inside = 0.0, outside = 0.0;
      for (std::size_t k = 0; k <= N / 2; ++k) {  // real signal: one-sided spectrum
        const double f = static_cast<double>(k) / (N * dt);
        const double p = std::norm(x[k]);
        if (f >= band.f_lo - kGuardHz && f <= band.f_hi + kGuardHz)
          inside += p;
        else
          outside += p;
      }
      INFO("out-of-band energy fraction " << outside / (inside + outside));
      CHECK(inside > 0.0);
      CHECK(outside / (inside + outside) <= kOutOfBandFraction);
    }
  }
}

TEST_CASE("multisine mean square is amplitude^2/2 in expectation over seeds", "[signal][pe]") {
  MultisineExcitation ms;
  ms.amplitude = {2.0};
  ms.f_lo = 0.5;
  ms.f_hi = 2.0;
  ms.tones = 10;
  std::vector<double> ratio;
  Eigen::VectorXd buf(1);
  for (int seed = 0; seed < kRmsSeeds; ++seed) {
    auto e = scl::signal::make_excitation(ms, 1, 0.01, static_cast<std::uint64_t>(seed) + 1000);
    double sq = 0.0;
    for (int k = 0; k < kRmsEnsembleSamples; ++k) {
      e->sample(buf);
      sq += buf(0) * buf(0);
    }
    ratio.push_back(sq / kRmsEnsembleSamples / (0.5 * ms.amplitude[0] * ms.amplitude[0]));
  }
  double mean = 0.0, var = 0.0;
  for (double r : ratio) mean += r / kRmsSeeds;
  for (double r : ratio) var += (r - mean) * (r - mean) / (kRmsSeeds - 1);
  const double se = std::sqrt(var / kRmsSeeds);
  INFO("mean square / (a²/2): mean " << mean << ", std " << std::sqrt(var) << ", s.e. " << se);
  CHECK(se <= 0.01);  // the spread per realisation is what the comment above says
  CHECK(std::abs(mean - 1.0) <= kSigmas * se);
}

TEST_CASE("multisine parameters are validated", "[signal][pe]") {
  const double dt = 0.01;  // Nyquist 50 Hz
  auto make = [&](double f_lo, double f_hi, int tones, std::vector<double> amp = {1.0}) {
    return scl::signal::make_excitation(MultisineExcitation{amp, f_lo, f_hi, tones}, 2, dt, 1);
  };
  CHECK_NOTHROW(make(1.0, 49.9, 5));
  CHECK_THROWS_AS(make(1.0, 50.0, 5), std::invalid_argument);  // at Nyquist
  CHECK_THROWS_AS(make(1.0, 80.0, 5), std::invalid_argument);  // above Nyquist
  CHECK_THROWS_AS(make(0.0, 2.0, 5), std::invalid_argument);
  CHECK_THROWS_AS(make(3.0, 2.0, 5), std::invalid_argument);
  CHECK_THROWS_AS(make(1.0, 2.0, 0), std::invalid_argument);
  CHECK_THROWS_AS(make(1.0, 2.0, 5, {1.0, 2.0, 3.0}), std::invalid_argument);  // 3 values, m = 2
  CHECK_THROWS_AS(scl::signal::make_excitation(GaussianExcitation{{0.0, 1.0, 2.0}, {1.0}}, 2, dt, 1),
                  std::invalid_argument);
}

TEST_CASE("broadcast expands one value or takes exactly n", "[signal]") {
  CHECK(scl::signal::broadcast({2.5}, 3, "x") == Eigen::Vector3d::Constant(2.5));
  CHECK(scl::signal::broadcast({1, 2, 3}, 3, "x") == Eigen::Vector3d(1, 2, 3));
  CHECK_THROWS_AS(scl::signal::broadcast({1, 2}, 3, "x"), std::invalid_argument);
  CHECK_THROWS_AS(scl::signal::broadcast({}, 3, "x"), std::invalid_argument);
}

TEST_CASE("saturation clamps every input to its bounds", "[signal]") {
  scl::signal::Saturation sat{Eigen::Vector3d(-1.0, -2.0, 0.0), Eigen::Vector3d(1.0, 2.0, 5.0)};
  Eigen::VectorXd u(3);
  u << 5.0, -3.0, 2.5;
  sat.apply(u);
  CHECK(u == Eigen::Vector3d(1.0, -2.0, 2.5));
  u << -1.0, 2.0, 0.0;  // on the bounds: unchanged
  sat.apply(u);
  CHECK(u == Eigen::Vector3d(-1.0, 2.0, 0.0));
  u << 0.3, -0.7, 4.9;  // inside: unchanged
  sat.apply(u);
  CHECK(u == Eigen::Vector3d(0.3, -0.7, 4.9));
}

TEST_CASE("measurement noise statistics and reproducibility", "[signal][noise]") {
  const Eigen::Vector3d mean(0.01, 0.0, -0.5);
  const Eigen::Vector3d sd(0.002, 0.5, 0.0);
  scl::signal::MeasurementNoise noise(mean, sd, 77);
  CHECK(noise.active());
  const Eigen::Vector3d x(1.0, -2.0, 3.0);
  Eigen::VectorXd y(3);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> first;
  for (int k = 0; k < kSamples; ++k) {
    noise.apply(x, y);
    const Eigen::Vector3d nu = y - x;
    if (k < 100) first.push_back(nu);
    sum += nu;
    sq += nu.cwiseProduct(nu);
  }
  const Eigen::Vector3d m = sum / kSamples;
  const Eigen::Vector3d var = sq / kSamples - m.cwiseProduct(m);
  for (int i = 0; i < 3; ++i) {
    INFO("state " << i << ": mean " << m(i) << ", std " << std::sqrt(std::max(0.0, var(i))));
    if (sd(i) == 0.0) {
      // A noise-free row is exactly offset by its mean.
      CHECK(var(i) == Approx(0.0).margin(1e-24));
      CHECK(m(i) == Approx(mean(i)).epsilon(1e-12));
    } else {
      CHECK(std::abs(m(i) - mean(i)) <= kSigmas * sd(i) / std::sqrt(kSamples));
      CHECK(std::abs(std::sqrt(var(i)) - sd(i)) <= kSigmas * sd(i) / std::sqrt(2.0 * kSamples));
    }
  }
  // Same seed, same noise.
  scl::signal::MeasurementNoise again(mean, sd, 77);
  for (const auto& nu : first) {
    again.apply(x, y);
    CHECK(((y - x) - nu).norm() == 0.0);
  }
  // Zero mean and std: inactive and exact.
  scl::signal::MeasurementNoise off(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), 1);
  CHECK_FALSE(off.active());
  off.apply(x, y);
  CHECK(y == x);
}

TEST_CASE("stream seeds separate stages, components and episodes", "[signal][rng]") {
  using scl::Stream;
  const auto s = scl::stream_seed(5, 0, Stream::kExcitation);
  CHECK(s == scl::stream_seed(5, 0, Stream::kExcitation));
  CHECK(s != scl::stream_seed(6, 0, Stream::kExcitation));
  CHECK(s != scl::stream_seed(5, 1, Stream::kExcitation));
  CHECK(s != scl::stream_seed(5, 0, Stream::kMeasurementNoise));
  CHECK(s != scl::stream_seed(5, 0, Stream::kExcitation, 1));
  Rng r(s);
  for (int i = 0; i < 1000; ++i) {
    const double u = r.uniform();
    REQUIRE(u >= 0.0);
    REQUIRE(u < 1.0);
  }
}
