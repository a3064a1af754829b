#include "io/summary_table.hpp"

#include <fmt/format.h>

#include <charconv>
#include <fstream>
#include <iterator>
#include <sstream>

#include "common/error.hpp"
#include "io/atomic_file.hpp"

namespace scl::io {

namespace {

// The columns of kSummaryHeader, for messages.
constexpr const char* kNames[] = {
    "seed",           "stage",          "stabilising",   "gain_error",
    "fss_entries",    "tracking_rmse",  "wall_seconds",  "interventions",
    "fss_unfiltered", "fss_certified",  "diverged",      "sim_time",
    "updates_accepted", "rejected_rank_deficient", "rejected_ill_conditioned",
    "rejected_non_finite", "rejected_singular_H_uu", "rejected_indefinite_H_uu",
    "filter_approve", "filter_suggest", "filter_backup", "filter_last_resort",
    "cost_suboptimality", "config"};
constexpr std::size_t kColumns = std::size(kNames);

}  // namespace

void write_summary_csv(const std::vector<SummaryRow>& rows, const std::string& path) {
  std::string text = std::string(kSummaryHeader) + "\n";
  for (const auto& r : rows)
    fmt::format_to(std::back_inserter(text),
                   "{},{},{},{:.10g},{},{:.10g},{:.6f},{},{},{},{},{:.10g},{},{},{},{},{},{},{},{},{},{},{:.10g},{}\n",
                   r.seed, r.stage, r.stabilising ? 1 : 0, r.gain_error, r.fss_entries,
                   r.tracking_rmse, r.wall_seconds, r.interventions, r.fss_unfiltered,
                   r.fss_certified, r.diverged ? 1 : 0, r.sim_time, r.updates_accepted,
                   r.rejected_rank_deficient, r.rejected_ill_conditioned, r.rejected_non_finite,
                   r.rejected_singular_huu, r.rejected_indefinite_huu, r.filter_approve,
                   r.filter_suggest, r.filter_backup, r.filter_last_resort, r.cost_suboptimality,
                   r.config);
  detail::write_file_atomically(path, text.data(), text.size(), "summary");
}

std::vector<SummaryRow> read_summary_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open summary");
  std::string line;
  if (!std::getline(in, line) || line.rfind("seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds", 0) != 0)
    throw InputError(path + ":1: expected the summary.csv header (" + std::string(kSummaryHeader) + ")");
  std::vector<SummaryRow> rows;
  for (int number = 2; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
    if (f.size() != 7 && f.size() != 9 && f.size() != 11 && f.size() != 13 &&
        f.size() != kColumns - 1 && f.size() != kColumns)
      throw InputError(fmt::format("{}:{}: expected {} columns (or 7, 9, 11, 13 or {} of earlier versions), got {}",
                                   path, number, kColumns, kColumns - 1, f.size()));
    // Every cell whole: "1x" or "0.01abc" is an error, not 1 or 0.01; counts are >= 0.
    const auto bad = [&](std::size_t column, const char* expected) {
      const std::size_t named = column + 1 == f.size() && f.size() > 7 ? kColumns - 1 : column;
      return InputError(fmt::format("{}:{}: column {} ({}): expected {}, got \"{}\"", path, number,
                                    column + 1, kNames[named], expected, f[column]));
    };
    const auto count = [&](std::size_t column) {
      std::int64_t v = 0;
      const std::string& c = f[column];
      const auto [end, ec] = std::from_chars(c.data(), c.data() + c.size(), v);
      if (c.empty() || ec != std::errc() || end != c.data() + c.size() || v < 0)
        throw bad(column, "an integer >= 0");
      return v;
    };
    const auto real = [&](std::size_t column) {
      double v = 0.0;
      const std::string& c = f[column];
      const auto [end, ec] = std::from_chars(c.data(), c.data() + c.size(), v);
      if (c.empty() || ec != std::errc() || end != c.data() + c.size()) throw bad(column, "a number");
      return v;
    };
    SummaryRow r;
    {
      const std::string& c = f[0];
      const auto [end, ec] = std::from_chars(c.data(), c.data() + c.size(), r.seed);
      if (c.empty() || ec != std::errc() || end != c.data() + c.size()) throw bad(0, "an integer >= 0");
    }
    const std::int64_t stage = count(1);
    if (stage > 1000000) throw bad(1, "a stage index <= 1000000");
    r.stage = static_cast<int>(stage);
    if (f[2] != "0" && f[2] != "1") throw bad(2, "0 or 1");
    r.stabilising = f[2] == "1";
    r.gain_error = real(3);
    r.fss_entries = count(4);
    r.tracking_rmse = real(5);
    r.wall_seconds = real(6);
    if (f.size() >= 9) r.interventions = count(7);
    if (f.size() >= 11) {
      r.fss_unfiltered = count(8);
      r.fss_certified = count(9);
    }
    if (f.size() >= 13) {
      if (f[10] != "0" && f[10] != "1") throw bad(10, "0 or 1");
      r.diverged = f[10] == "1";
      r.sim_time = real(11);
    }
    if (f.size() >= kColumns - 1) {
      std::int64_t* counts[] = {&r.updates_accepted,        &r.rejected_rank_deficient,
                                &r.rejected_ill_conditioned, &r.rejected_non_finite,
                                &r.rejected_singular_huu,    &r.rejected_indefinite_huu,
                                &r.filter_approve,           &r.filter_suggest,
                                &r.filter_backup,            &r.filter_last_resort};
      for (std::size_t i = 0; i < std::size(counts); ++i) *counts[i] = count(12 + i);
    }
    if (f.size() == kColumns) r.cost_suboptimality = real(22);
    if (f.size() >= 9) {
      r.config = f.back();
      if (r.config.empty()) throw bad(f.size() - 1, "a config name");
    }
    rows.push_back(r);
  }
  return rows;
}

}  // namespace scl::io
