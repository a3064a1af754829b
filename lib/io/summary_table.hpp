#pragma once
// The per-run, per-stage table of a sweep: summary.csv (and summary.h5 from `scl merge`).
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace scl::io {

struct SummaryRow {
  std::uint64_t seed{0};
  int stage{0};
  bool stabilising{false};
  double gain_error{0.0};
  std::int64_t fss_entries{0};
  double tracking_rmse{0.0};
  double wall_seconds{0.0};
  std::int64_t interventions{0};
  std::int64_t fss_unfiltered{0};  ///< FSS steps with no filter active (before the first model)
  std::int64_t fss_certified{0};   ///< FSS steps after the filter's first certificate
  bool diverged{false};  ///< the state diverged and the stage ended early (see sim_time)
  double sim_time{0.0};  ///< s simulated in the stage (steps · dt)
  // Why learning stalls: accepted kernel updates and the rejected ones by reason
  // (agent::UpdateStatus; the README's kernel/status legend).
  std::int64_t updates_accepted{0};
  std::int64_t rejected_rank_deficient{0};
  std::int64_t rejected_ill_conditioned{0};
  std::int64_t rejected_non_finite{0};
  std::int64_t rejected_singular_huu{0};
  std::int64_t rejected_indefinite_huu{0};
  // Certification: steps per safety-filter mode while the filter was active (safety::Mode);
  // approve + suggest are the certified steps.
  std::int64_t filter_approve{0};
  std::int64_t filter_suggest{0};
  std::int64_t filter_backup{0};
  std::int64_t filter_last_resort{0};
  /// (J(K) − J*)/J* of the stage's final gain (StageMetrics); NaN in files without the column.
  double cost_suboptimality{std::numeric_limits<double>::quiet_NaN()};
  std::string config;
};

/// Column names, in file order; the first seven are the contract of issue 2. Later versions
/// added columns before `config`, which stays last.
inline const char* kSummaryHeader =
    "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,fss_unfiltered,"
    "fss_certified,diverged,sim_time,updates_accepted,rejected_rank_deficient,rejected_ill_conditioned,"
    "rejected_non_finite,rejected_singular_H_uu,rejected_indefinite_H_uu,filter_approve,filter_suggest,"
    "filter_backup,filter_last_resort,cost_suboptimality,config";

/// Writes the rows atomically (temporary + rename). @throws RunError.
void write_summary_csv(const std::vector<SummaryRow>& rows, const std::string& path);
/// Reads a summary.csv: the 24-column form and the 7-, 9-, 11-, 13- and 23-column forms of
/// earlier versions (the columns they lack read as 0, cost_suboptimality as NaN, a 7-column
/// row's config as "").
/// @throws InputError "path:line: ..." on a malformed file.
std::vector<SummaryRow> read_summary_csv(const std::string& path);

}  // namespace scl::io
