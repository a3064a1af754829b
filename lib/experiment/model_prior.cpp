#include "experiment/model_prior.hpp"

#include <cmath>
#include <limits>

#include "common/glob.hpp"
#include "interval/propagation.hpp"
#include "plant/lti.hpp"

namespace scl::experiment {

namespace {

bool matches(const std::vector<std::string>& patterns, const std::string& name) {
  for (const auto& p : patterns)
    if (glob_match(p.c_str(), name.c_str())) return true;
  return false;
}

// One matrix (A: column signals are states, B: inputs) of the prior.
void fill(const CarrySpec& spec, const Eigen::MatrixXd* prev_c, const Eigen::MatrixXd* prev_r,
          const std::vector<std::string>& prev_rows, const std::vector<std::string>& prev_cols,
          const std::vector<std::string>& rows, const std::vector<std::string>& cols,
          bool identity_centre, Eigen::MatrixXd& c, Eigen::MatrixXd& r) {
  const auto nr = static_cast<Eigen::Index>(rows.size());
  const auto nc = static_cast<Eigen::Index>(cols.size());
  c.resize(nr, nc);
  r.resize(nr, nc);
  for (Eigen::Index i = 0; i < nr; ++i) {
    const std::string& rn = rows[static_cast<std::size_t>(i)];
    const int pi = prev_c != nullptr ? plant::index_of(prev_rows, rn) : -1;
    for (Eigen::Index j = 0; j < nc; ++j) {
      const std::string& cn = cols[static_cast<std::size_t>(j)];
      const int pj = pi >= 0 ? plant::index_of(prev_cols, cn) : -1;
      if (pj >= 0) {
        c(i, j) = (*prev_c)(pi, pj);
        r(i, j) = std::nextafter((*prev_r)(pi, pj) + spec.margin,
                                 std::numeric_limits<double>::infinity());
        continue;
      }
      c(i, j) = identity_centre && rn == cn ? 1.0 : 0.0;
      r(i, j) = spec.new_radius;
      for (const auto& b : spec.bounds)
        if (matches(b.rows, rn) && matches(b.cols, cn)) {
          c(i, j) = 0.5 * (b.lower + b.upper);
          r(i, j) = std::nextafter(std::max(b.upper - c(i, j), c(i, j) - b.lower),
                                   std::numeric_limits<double>::infinity());
        }
    }
  }
}

// A prior entry's ends, computed from its centre and radius (OnTheFly) or read (Stored).
// interval::next_up / next_down: std::nextafter towards ±inf without the libm call (bit for bit
// the same values; this runs at every solve and the call was 3 % of the default experiment).
struct OnTheFly {
  const Eigen::MatrixXd& c;
  const Eigen::MatrixXd& r;
  double lo(Eigen::Index i, Eigen::Index j) const { return interval::next_down(c(i, j) - r(i, j)); }
  double hi(Eigen::Index i, Eigen::Index j) const { return interval::next_up(c(i, j) + r(i, j)); }
};
struct Stored {
  const Eigen::MatrixXd& lo_;
  const Eigen::MatrixXd& hi_;
  double lo(Eigen::Index i, Eigen::Index j) const { return lo_(i, j); }
  double hi(Eigen::Index i, Eigen::Index j) const { return hi_(i, j); }
};

template <class Prior>
int intersect_matrix(const Prior& prior, const Eigen::MatrixXd& dc, const Eigen::MatrixXd& dr,
                     Eigen::MatrixXd& c, Eigen::MatrixXd& r) {
  using interval::next_down;
  using interval::next_up;
  int conflicts = 0;
  for (Eigen::Index j = 0; j < dc.cols(); ++j)
    for (Eigen::Index i = 0; i < dc.rows(); ++i) {
      // Ends rounded outward, so [lo, hi] holds the exact intersection of the two intervals.
      const double lo = std::max(prior.lo(i, j), next_down(dc(i, j) - dr(i, j)));
      const double hi = std::min(prior.hi(i, j), next_up(dc(i, j) + dr(i, j)));
      if (!(lo <= hi)) {
        ++conflicts;
        c(i, j) = dc(i, j);
        r(i, j) = dr(i, j);
        continue;
      }
      const double mid = 0.5 * (lo + hi);
      c(i, j) = mid;
      r(i, j) = next_up(std::max(hi - mid, mid - lo));
    }
  return conflicts;
}

template <class Prior>
int intersect_model(const sysid::UncertainModel& prior, const Prior& prior_A, const Prior& prior_B,
                    const sysid::UncertainModel& data, sysid::UncertainModel& out) {
  int conflicts = intersect_matrix(prior_A, data.A, data.dA, out.A, out.dA);
  conflicts += intersect_matrix(prior_B, data.B, data.dB, out.B, out.dB);
  // The prior's F is the stage's own reference generator, exactly.
  out.F = prior.F;
  out.dF = prior.dF;
  out.valid = data.valid;
  out.samples = data.samples;
  return conflicts;
}

}  // namespace

sysid::UncertainModel carried_prior(const CarrySpec& spec, const sysid::UncertainModel& previous,
                                    const std::vector<std::string>& previous_states,
                                    const std::vector<std::string>& previous_inputs,
                                    const std::vector<std::string>& states,
                                    const std::vector<std::string>& inputs,
                                    const Eigen::MatrixXd& F) {
  sysid::UncertainModel out;
  const bool have = previous.valid;
  fill(spec, have ? &previous.A : nullptr, have ? &previous.dA : nullptr, previous_states,
       previous_states, states, states, true, out.A, out.dA);
  fill(spec, have ? &previous.B : nullptr, have ? &previous.dB : nullptr, previous_states,
       previous_inputs, states, inputs, false, out.B, out.dB);
  out.F = F;
  out.dF = Eigen::MatrixXd::Zero(F.rows(), F.cols());
  out.valid = true;
  return out;
}

int intersect(const sysid::UncertainModel& prior, const sysid::UncertainModel& data,
              sysid::UncertainModel& out) {
  return intersect_model(prior, OnTheFly{prior.A, prior.dA}, OnTheFly{prior.B, prior.dB}, data, out);
}

PriorEnds prior_ends(const sysid::UncertainModel& prior) {
  PriorEnds ends;
  const auto fill_ends = [](const OnTheFly& entry, Eigen::MatrixXd& lo, Eigen::MatrixXd& hi) {
    lo.resize(entry.c.rows(), entry.c.cols());
    hi.resize(entry.c.rows(), entry.c.cols());
    for (Eigen::Index j = 0; j < lo.cols(); ++j)
      for (Eigen::Index i = 0; i < lo.rows(); ++i) {
        lo(i, j) = entry.lo(i, j);
        hi(i, j) = entry.hi(i, j);
      }
  };
  fill_ends(OnTheFly{prior.A, prior.dA}, ends.A_lo, ends.A_hi);
  fill_ends(OnTheFly{prior.B, prior.dB}, ends.B_lo, ends.B_hi);
  return ends;
}

int intersect(const sysid::UncertainModel& prior, const PriorEnds& ends,
              const sysid::UncertainModel& data, sysid::UncertainModel& out) {
  return intersect_model(prior, Stored{ends.A_lo, ends.A_hi}, Stored{ends.B_lo, ends.B_hi}, data, out);
}

}  // namespace scl::experiment
