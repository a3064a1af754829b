// scl stats SUMMARY...: per config and stage, the run count, the stabilising and FSS-entry rates
// with 95 % Wilson score intervals, the runs whose stage diverged (ended early), the runs with FSS
// steps before the first model ("unfilt.") and with FSS steps after the filter's first certificate
// ("certified"), gain-error and RMSE quantiles, interventions and wall time, the share of kernel
// updates rejected, and the safety filter's active steps with the certified share (approve +
// suggest) and the share of each mode.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "commands.hpp"
#include "common.hpp"
#include "io/summary_table.hpp"

namespace scl::app {

namespace {

/// 95 % Wilson score interval for k successes in n trials.
std::pair<double, double> wilson(std::size_t k, std::size_t n) {
  if (n == 0) return {std::nan(""), std::nan("")};
  const double z = 1.959963984540054, nn = static_cast<double>(n), p = static_cast<double>(k) / nn;
  const double centre = (p + z * z / (2 * nn)) / (1 + z * z / nn);
  const double half = z * std::sqrt(p * (1 - p) / nn + z * z / (4 * nn * nn)) / (1 + z * z / nn);
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

/// Quantile q of the finite values (linear interpolation); NaN if none.
double quantile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

/// Quantile q of the non-NaN values, +∞ counted as the largest (a cost suboptimality is ∞ for a
/// gain whose cost is unbounded); NaN if none.
double quantile_with_inf(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return std::isnan(x); }), v.end());
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  if (std::isinf(v[hi])) return pos == static_cast<double>(lo) ? v[lo] : v[hi];
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

/// The share Σc/Σa of the runs' counts c_i of a_i, with a 95 % interval that treats runs (not
/// steps, which are correlated within a run) as the independent units: the ratio estimator's
/// standard error √(Σ (c_i − R a_i)² / (n (n − 1))) / ā, normal approximation, clipped to [0, 1].
/// NaN bounds for fewer than two runs with a > 0.
struct Share {
  double share{std::nan("")}, low{std::nan("")}, high{std::nan("")};
  std::int64_t part{0}, whole{0};
};
Share ratio_share(const std::vector<std::pair<std::int64_t, std::int64_t>>& part_whole) {
  Share s;
  std::size_t n = 0;
  for (const auto& [c, a] : part_whole) {
    s.part += c;
    s.whole += a;
    n += a > 0;
  }
  if (s.whole == 0) return s;
  s.share = static_cast<double>(s.part) / static_cast<double>(s.whole);
  if (n < 2) return s;
  const double mean_whole = static_cast<double>(s.whole) / static_cast<double>(part_whole.size());
  double ss = 0.0;
  for (const auto& [c, a] : part_whole) {
    const double r = static_cast<double>(c) - s.share * static_cast<double>(a);
    ss += r * r;
  }
  const double k = static_cast<double>(part_whole.size());
  const double se = std::sqrt(ss / (k * (k - 1.0))) / mean_whole;
  s.low = std::max(0.0, s.share - 1.959963984540054 * se);
  s.high = std::min(1.0, s.share + 1.959963984540054 * se);
  return s;
}

/// "93.1% [91.0, 95.2]" (or "93.1% (1 run)" without an interval, "-" for no steps).
std::string format_share(const Share& s) {
  if (s.whole == 0) return "-";
  if (std::isnan(s.low)) return fmt::format("{:.1f}% (no CI)", 100.0 * s.share);
  return fmt::format("{:.1f}% [{:.1f}, {:.1f}]", 100.0 * s.share, 100.0 * s.low, 100.0 * s.high);
}

}  // namespace

void add_stats_command(CLI::App& app, Globals& globals) {
  auto inputs = std::make_shared<std::vector<std::string>>();
  CLI::App* cmd = app.add_subcommand("stats", "statistics of sweep summaries, per config and stage");
  cmd->footer("Example: scl stats sweep/summary.csv (from scl sweep ... --out sweep)");
  cmd->add_option("summary", *inputs, "summary.csv files (or directories holding one)")->required();
  cmd->callback([inputs, &globals]() {
    namespace fs = std::filesystem;
    std::map<std::pair<std::string, int>, std::vector<io::SummaryRow>> groups;
    for (const auto& in : *inputs) {
      const fs::path p = fs::is_directory(in) ? fs::path(in) / "summary.csv" : fs::path(in);
      for (auto r : io::read_summary_csv(p.string())) {
        if (r.config.empty()) r.config = p.parent_path().filename().string();
        groups[{r.config, r.stage}].push_back(r);
      }
    }
    // FSS columns count runs: with FSS steps before the first model ("unfilt."), with FSS steps
    // while the filter is active, i.e. from the first model on ("filt."), and after the
    // filter's first certificate ("certif.", a subset of "filt."). The filter columns count
    // steps: the filter-active steps of all runs, the certified share (approve + suggest) with a
    // 95 % interval over runs, and the share of each mode.
    fmt::print("{:<26} {:>5} {:>5} {:>22} {:>8} {:>22} {:>12} {:>10} {:>12} {:>30} {:>20} {:>9} {:>12} {:>9} {:>12} "
               "{:>22} {:>27} {:>22}\n",
               "config", "stage", "runs", "stabilising [95% CI]", "diverged", "FSS entry [95% CI]", "FSS unfilt.",
               "FSS filt.", "FSS certif.", "gain error q10/q50/q90", "RMSE q50 (q90)", "interv.", "wall q50 [s]",
               "upd. rej.", "filter steps", "certified [95% CI]", "appr/sugg/back/last [%]",
               "cost subopt. q50 (q90)");
    for (const auto& [key, rows] : groups) {
      const std::size_t n = rows.size();
      std::size_t stab = 0, diverged = 0, fss = 0, fss_unfiltered = 0, fss_filtered = 0, fss_certified = 0;
      std::int64_t attempted = 0, rejected = 0, modes[4] = {0, 0, 0, 0};
      std::vector<double> ge, rmse, wall, interv, subopt;
      std::vector<std::pair<std::int64_t, std::int64_t>> certified;  // (approve + suggest, active) per run
      for (const auto& r : rows) {
        stab += r.stabilising;
        diverged += r.diverged;
        fss += r.fss_entries > 0;
        fss_unfiltered += r.fss_unfiltered > 0;
        fss_filtered += r.fss_entries > r.fss_unfiltered;
        fss_certified += r.fss_certified > 0;
        ge.push_back(r.gain_error);
        if (!std::isnan(r.cost_suboptimality)) subopt.push_back(r.cost_suboptimality);
        rmse.push_back(r.tracking_rmse);
        wall.push_back(r.wall_seconds);
        interv.push_back(static_cast<double>(r.interventions));
        const std::int64_t rej = r.rejected_rank_deficient + r.rejected_ill_conditioned + r.rejected_non_finite +
                                 r.rejected_singular_huu + r.rejected_indefinite_huu;
        rejected += rej;
        attempted += r.updates_accepted + rej;
        const std::int64_t run_modes[4] = {r.filter_approve, r.filter_suggest, r.filter_backup, r.filter_last_resort};
        for (int i = 0; i < 4; ++i) modes[i] += run_modes[i];
        certified.emplace_back(r.filter_approve + r.filter_suggest,
                               run_modes[0] + run_modes[1] + run_modes[2] + run_modes[3]);
      }
      const auto [s_lo, s_hi] = wilson(stab, n);
      const auto [f_lo, f_hi] = wilson(fss, n);
      const Share cert = ratio_share(certified);
      const double active = static_cast<double>(cert.whole);
      const std::string mode_shares =
          cert.whole == 0 ? "-"
                          : fmt::format("{:.1f}/{:.1f}/{:.1f}/{:.1f}", 100 * modes[0] / active, 100 * modes[1] / active,
                                        100 * modes[2] / active, 100 * modes[3] / active);
      const std::string rejected_share =
          attempted == 0 ? "-" : fmt::format("{:.1f}%", 100.0 * static_cast<double>(rejected) / static_cast<double>(attempted));
      fmt::print("{:<26} {:>5} {:>5} {:>6.1f}% [{:>5.1f}, {:>5.1f}] {:>8} {:>6.1f}% [{:>5.1f}, {:>5.1f}] {:>12} {:>10} {:>12} {:>9.3g} {:>9.3g} {:>9.3g} {:>10.3g} ({:>7.3g}) {:>9.0f} {:>12.4f} {:>9} {:>12} {:>22} {:>27} {:>22}\n",
                 key.first, key.second, n, 100.0 * stab / n, 100 * s_lo, 100 * s_hi, diverged, 100.0 * fss / n,
                 100 * f_lo, 100 * f_hi, fss_unfiltered, fss_filtered, fss_certified, quantile(ge, 0.1), quantile(ge, 0.5), quantile(ge, 0.9),
                 quantile(rmse, 0.5), quantile(rmse, 0.9), quantile(interv, 0.5), quantile(wall, 0.5), rejected_share,
                 cert.whole, format_share(cert), mode_shares,
                 subopt.empty() ? std::string("-")
                                : fmt::format("{:.3g} ({:.3g})", quantile_with_inf(subopt, 0.5),
                                              quantile_with_inf(subopt, 0.9)));
    }
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
