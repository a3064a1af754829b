#pragma once
// Explicitly seeded random streams. No global state: every component owns a Rng derived from
// (seed, run, stage, component) by stream_seed(). The generator (xoshiro256**) and the normal
// sampler (Marsaglia polar) are implemented here so results do not depend on the standard
// library's distribution implementations.
#include <cmath>
#include <cstdint>

namespace scl {

/// SplitMix64 step; used to expand and mix seeds.
inline std::uint64_t splitmix64(std::uint64_t& s) {
  std::uint64_t z = (s += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// Component identifiers for stream derivation (values are part of the reproducibility contract).
enum class Stream : std::uint64_t {
  kInitialState = 1,
  kReferencePhase = 2,
  kExcitation = 3,
  kMeasurementNoise = 4,
  kSafety = 5,
  kSupervisorExcitation = 6,
};

/// Seed of the stream for (seed, stage, component, episode).
inline std::uint64_t stream_seed(std::uint64_t seed, int stage, Stream component, int episode = 0) {
  std::uint64_t s = seed;
  std::uint64_t h = splitmix64(s);
  s = h ^ (static_cast<std::uint64_t>(stage) + 0x1000);
  h = splitmix64(s);
  s = h ^ static_cast<std::uint64_t>(component);
  h = splitmix64(s);
  s = h ^ (static_cast<std::uint64_t>(episode) + 0x7000);
  return splitmix64(s);
}

class Rng {
 public:
  explicit Rng(std::uint64_t seed = 0) { reseed(seed); }
  void reseed(std::uint64_t seed) {
    std::uint64_t s = seed;
    for (auto& w : s_) w = splitmix64(s);
    has_spare_ = false;
  }
  std::uint64_t next_u64() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Standard normal (Marsaglia polar method).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * uniform() - 1.0;
      v = 2.0 * uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    has_spare_ = true;
    return u * f;
  }
  double normal(double mean, double std) { return mean + std * normal(); }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4]{};
  double spare_{0.0};
  bool has_spare_{false};
};

}  // namespace scl
