#include "io/summary_table.hpp"

#include <fmt/format.h>
#include <fstream>
#include <iterator>
#include <sstream>

#include "common/error.hpp"
#include "io/atomic_file.hpp"

namespace scl::io {

void write_summary_csv(const std::vector<SummaryRow>& rows, const std::string& path) {
  std::string text = std::string(kSummaryHeader) + "\n";
  for (const auto& r : rows)
    fmt::format_to(std::back_inserter(text), "{},{},{},{:.10g},{},{:.10g},{:.6f},{},{},{},{},{:.10g},{}\n",
                   r.seed, r.stage, r.stabilising ? 1 : 0, r.gain_error, r.fss_entries,
                   r.tracking_rmse, r.wall_seconds, r.interventions, r.fss_unfiltered,
                   r.fss_certified, r.diverged ? 1 : 0, r.sim_time, r.config);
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
    if (f.size() != 7 && f.size() != 9 && f.size() != 11 && f.size() != 13)
      throw InputError(fmt::format("{}:{}: expected 7, 9, 11 or 13 columns, got {}", path, number, f.size()));
    try {
      SummaryRow r;
      std::size_t used = 0;
      r.seed = std::stoull(f[0], &used);
      r.stage = std::stoi(f[1]);
      r.stabilising = std::stoi(f[2]) != 0;
      r.gain_error = std::stod(f[3]);
      r.fss_entries = std::stoll(f[4]);
      r.tracking_rmse = std::stod(f[5]);
      r.wall_seconds = std::stod(f[6]);
      if (f.size() >= 9) r.interventions = std::stoll(f[7]);
      if (f.size() >= 11) {
        r.fss_unfiltered = std::stoll(f[8]);
        r.fss_certified = std::stoll(f[9]);
      }
      if (f.size() == 13) {
        r.diverged = std::stoi(f[10]) != 0;
        r.sim_time = std::stod(f[11]);
      }
      if (f.size() >= 9) r.config = f.back();
      rows.push_back(r);
    } catch (const std::exception&) {
      throw InputError(fmt::format("{}:{}: expected numbers in the first columns, got \"{}\"", path, number, line));
    }
  }
  return rows;
}

}  // namespace scl::io
