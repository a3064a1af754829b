#include "safety/safe_set.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace scl::safety {

SafeSet::SafeSet(std::vector<int> restricted, Eigen::VectorXd fss_lower, Eigen::VectorXd fss_upper,
                 Eigen::VectorXd reach)
    : restricted_(std::move(restricted)),
      fss_lower_(std::move(fss_lower)),
      fss_upper_(std::move(fss_upper)),
      reach_(std::move(reach)) {
  const auto r = static_cast<Eigen::Index>(restricted_.size());
  if (fss_lower_.size() != r || fss_upper_.size() != r || reach_.size() != r)
    throw std::invalid_argument("SafeSet: one FSS bound and reach per restricted state");
  lower_ = Eigen::VectorXd::Constant(r, std::numeric_limits<double>::infinity());
  upper_ = Eigen::VectorXd::Constant(r, -std::numeric_limits<double>::infinity());
}

bool SafeSet::observe(const Eigen::Ref<const Eigen::VectorXd>& X) {
  bool safe = true;
  for (std::size_t i = 0; i < restricted_.size(); ++i) {
    const auto j = static_cast<Eigen::Index>(i);
    const double v = X(restricted_[i]);
    safe = safe && v - reach_(j) > fss_lower_(j) && v + reach_(j) < fss_upper_(j);
  }
  if (!safe) return false;
  for (std::size_t i = 0; i < restricted_.size(); ++i) {
    const auto j = static_cast<Eigen::Index>(i);
    const double v = X(restricted_[i]);
    lower_(j) = std::min(lower_(j), v - reach_(j));
    upper_(j) = std::max(upper_(j), v + reach_(j));
  }
  return true;
}

bool SafeSet::in_fss(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  for (std::size_t i = 0; i < restricted_.size(); ++i) {
    const auto j = static_cast<Eigen::Index>(i);
    const double v = x(restricted_[i]);
    if (!(v > fss_lower_(j) && v < fss_upper_(j))) return true;
  }
  return false;
}

VisitedIndex::VisitedIndex(std::vector<int> states, Eigen::VectorXd delta, int capacity_log2, int per_cell,
                           bool neighbours)
    : states_(std::move(states)),
      delta_(std::move(delta)),
      capacity_(std::int64_t{1} << capacity_log2),
      per_cell_(per_cell),
      neighbours_(neighbours) {
  lo_.assign(states_.size(), 0);
  hi_.assign(states_.size(), 0);
  cell_.assign(states_.size(), 0);
  if (delta_.size() != static_cast<Eigen::Index>(states_.size()) || !(delta_.array() > 0.0).all())
    throw std::invalid_argument("VisitedIndex: one positive delta per closeness state");
  inv_delta_ = delta_.cwiseInverse();
  keys_.assign(static_cast<std::size_t>(capacity_), 0);
  used_.assign(static_cast<std::size_t>(capacity_), 0);
  count_.assign(static_cast<std::size_t>(capacity_), 0);
  reps_.reset(new double[static_cast<std::size_t>(capacity_) * static_cast<std::size_t>(per_cell_) * states_.size()]);
}

std::int64_t VisitedIndex::cell_index(double x, double delta, double inv) {
  // The cell is floor(fl(x/δ)); the division dominated the closeness test (called at every step
  // of every projection past h_min). Where no rounding underflows (inv = fl(1/δ) normal, and
  // |x/δ| >= 2⁻⁹⁶⁸, far above the smallest normal), q = fl(x·inv) and fl(x/δ) both lie within
  // 1.5 ε|x/δ| of each other (ε = 2⁻⁵², three roundings of relative error ε/2), so where q is
  // more than 4 ε|q| from every integer the two have the same floor. Elsewhere (near a cell
  // boundary, |q| < 2⁻⁹⁶⁸ or >= 2⁵⁰, a subnormal or infinite inv, NaN, ±inf) the division
  // decides. Either way the cell of the division.
  const double q = x * inv;
  const double aq = std::abs(q);
  double c = std::floor(q);
  const double margin = 4.0 * std::numeric_limits<double>::epsilon() * aq;
  if (!(aq >= 0x1p-968 && inv >= std::numeric_limits<double>::min() &&
        inv <= std::numeric_limits<double>::max() && q - c > margin && (c + 1.0) - q > margin))
    c = std::floor(x / delta);
  return static_cast<std::int64_t>(std::max(-1e15, std::min(1e15, c)));
}

std::uint64_t VisitedIndex::key_of(const std::int64_t* cell) const {
  std::uint64_t h = 0x9E3779B97F4A7C15ULL;
  for (std::size_t i = 0; i < states_.size(); ++i) {
    const auto q = static_cast<std::uint64_t>(cell[i]);
    h ^= q + 0x9E3779B97F4A7C15ULL + (h << 6) + (h >> 2);
    h *= 0xBF58476D1CE4E5B9ULL;
  }
  return h;
}

std::uint64_t VisitedIndex::key(const Eigen::Ref<const Eigen::VectorXd>& X) const {
  for (std::size_t i = 0; i < states_.size(); ++i)
    cell_[i] = cell_index(X(states_[i]), delta_(static_cast<Eigen::Index>(i)),
                          inv_delta_(static_cast<Eigen::Index>(i)));
  return key_of(cell_.data());
}

std::int64_t VisitedIndex::find(std::uint64_t k) const {
  const std::int64_t mask = capacity_ - 1;
  auto s = static_cast<std::int64_t>(k & static_cast<std::uint64_t>(mask));
  for (std::int64_t probe = 0; probe < capacity_; ++probe, s = (s + 1) & mask) {
    const auto u = static_cast<std::size_t>(s);
    if (!used_[u]) return -1;
    if (keys_[u] == k) return s;
  }
  return -1;
}

std::int64_t VisitedIndex::insert(std::uint64_t k) {
  const std::int64_t found = find(k);
  if (found >= 0) return found;
  if (cells_ * 4 >= capacity_ * 3) return -1;  // keep the table at most 75 % full
  const std::int64_t mask = capacity_ - 1;
  auto s = static_cast<std::int64_t>(k & static_cast<std::uint64_t>(mask));
  while (used_[static_cast<std::size_t>(s)]) s = (s + 1) & mask;
  used_[static_cast<std::size_t>(s)] = 1;
  keys_[static_cast<std::size_t>(s)] = k;
  ++cells_;
  return s;
}

void VisitedIndex::add(const Eigen::Ref<const Eigen::VectorXd>& X) {
  if (!X.allFinite()) return;
  const std::int64_t s = insert(key(X));
  if (s < 0) return;
  int& c = count_[static_cast<std::size_t>(s)];
  if (c >= per_cell_) return;
  const std::size_t k = states_.size();
  double* rep = reps_.get() + (static_cast<std::size_t>(s) * static_cast<std::size_t>(per_cell_) + static_cast<std::size_t>(c)) * k;
  for (std::size_t i = 0; i < k; ++i) rep[i] = X(states_[i]);
  ++c;
  ++stored_;
}

bool VisitedIndex::narrow(const Eigen::Ref<const Eigen::VectorXd>& rad) const {
  for (std::size_t i = 0; i < states_.size(); ++i)
    if (!(rad(states_[i]) <= delta_(static_cast<Eigen::Index>(i)))) return false;
  return true;
}

bool VisitedIndex::close(const Eigen::Ref<const Eigen::VectorXd>& mid, const Eigen::Ref<const Eigen::VectorXd>& rad) const {
  if (!mid.allFinite()) return false;
  if (!neighbours_) {
    const std::int64_t s = find(key(mid));
    return s >= 0 && slot_close(s, mid, rad);
  }
  // Every cell that can hold a v with |v_i − mid_i| <= t_i = δ_i − rad_i: floor(v/δ) is monotone
  // in v, so those of v in [next_down(mid − t), next_up(mid + t)] (outward, F2 of
  // interval/propagation.hpp) — at most 3 per state since 2t < 2δ.
  const std::size_t k = states_.size();
  for (std::size_t i = 0; i < k; ++i) {
    const auto ii = static_cast<Eigen::Index>(i);
    const double m = mid(states_[i]), t = delta_(ii) - rad(states_[i]);
    if (!(t >= 0.0)) return false;
    lo_[i] = cell_index(interval::next_down(m - t), delta_(ii), inv_delta_(ii));
    hi_[i] = cell_index(interval::next_up(m + t), delta_(ii), inv_delta_(ii));
    cell_[i] = lo_[i];
  }
  for (;;) {
    const std::int64_t s = find(key_of(cell_.data()));
    if (s >= 0 && slot_close(s, mid, rad)) return true;
    std::size_t i = 0;  // odometer over the cell ranges
    while (i < k && cell_[i] == hi_[i]) cell_[i] = lo_[i], ++i;
    if (i == k) return false;
    ++cell_[i];
  }
}

bool VisitedIndex::slot_close(std::int64_t s, const Eigen::Ref<const Eigen::VectorXd>& mid,
                              const Eigen::Ref<const Eigen::VectorXd>& rad) const {
  const std::size_t k = states_.size();
  const int c = count_[static_cast<std::size_t>(s)];
  for (int j = 0; j < c; ++j) {
    const double* rep = reps_.get() + (static_cast<std::size_t>(s) * static_cast<std::size_t>(per_cell_) + static_cast<std::size_t>(j)) * k;
    bool inside = true;
    for (std::size_t i = 0; i < k && inside; ++i)
      inside = std::abs(mid(states_[i]) - rep[i]) + rad(states_[i]) <= delta_(static_cast<Eigen::Index>(i));
    if (inside) return true;
  }
  return false;
}

}  // namespace scl::safety
