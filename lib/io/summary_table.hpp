#pragma once
// The per-run, per-stage table of a sweep: summary.csv (and summary.h5 from `scl merge`).
#include <cstdint>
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
  std::string config;
};

/// Column names, in file order; the first seven are the contract of issue 2.
inline const char* kSummaryHeader =
    "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,fss_unfiltered,"
    "fss_certified,diverged,sim_time,config";

/// Writes the rows atomically (temporary + rename). @throws RunError.
void write_summary_csv(const std::vector<SummaryRow>& rows, const std::string& path);
/// Reads a summary.csv (the seven-, nine- and eleven-column forms of earlier versions too).
/// @throws InputError "path:line: ..." on a malformed file.
std::vector<SummaryRow> read_summary_csv(const std::string& path);

}  // namespace scl::io
