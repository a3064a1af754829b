// scl merge DIR... --out DIR: combines the summary.csv of sweep shards into one summary.csv and a
// summary.h5. Rows are keyed by (config, seed, stage); a key present twice must agree.
#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <tuple>

#include "commands.hpp"
#include "common.hpp"
#include "common/error.hpp"
#include "io/hdf5_writer.hpp"
#include "io/summary_table.hpp"

namespace scl::app {

namespace {

bool same_outcome(const io::SummaryRow& a, const io::SummaryRow& b) {
  auto eq = [](double x, double y) { return x == y || (x != x && y != y); };  // NaN == NaN here
  return a.stabilising == b.stabilising && eq(a.gain_error, b.gain_error) &&
         a.fss_entries == b.fss_entries && eq(a.tracking_rmse, b.tracking_rmse) &&
         a.interventions == b.interventions && a.fss_unfiltered == b.fss_unfiltered &&
         a.fss_certified == b.fss_certified && a.diverged == b.diverged &&
         eq(a.sim_time, b.sim_time);
}

}  // namespace

void add_merge_command(CLI::App& app, Globals& globals) {
  auto inputs = std::make_shared<std::vector<std::string>>();
  auto out = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("merge", "combine sweep shard outputs into one summary.csv and summary.h5");
  cmd->add_option("inputs", *inputs, "shard directories (or summary.csv files)")->required();
  cmd->add_option("--out", *out, "output directory")->required();
  cmd->callback([inputs, out, &globals]() {
    namespace fs = std::filesystem;
    std::map<std::tuple<std::string, std::uint64_t, int>, io::SummaryRow> rows;
    std::size_t read = 0;
    for (const auto& in : *inputs) {
      const fs::path p = fs::is_directory(in) ? fs::path(in) / "summary.csv" : fs::path(in);
      for (const auto& r : io::read_summary_csv(p.string())) {
        ++read;
        const auto key = std::make_tuple(r.config, r.seed, r.stage);
        const auto [it, inserted] = rows.emplace(key, r);
        if (!inserted && !same_outcome(it->second, r))
          throw InputError(fmt::format("{}: seed {} stage {} of '{}' disagrees with an earlier shard", p.string(),
                                       r.seed, r.stage, r.config));
      }
    }
    std::vector<io::SummaryRow> table;
    for (const auto& [key, r] : rows) table.push_back(r);
    io::ensure_writable((fs::path(*out) / "summary.csv").string());
    io::write_summary_csv(table, (fs::path(*out) / "summary.csv").string());
    io::write_summary_hdf5(table, (fs::path(*out) / "summary.h5").string());
    if (!globals.quiet)
      eprint("scl merge: {} rows read, {} unique (config, seed, stage); wrote {}/summary.csv and summary.h5\n",
                 read, table.size(), *out);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
