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
#include "shard_pack.hpp"
#include "io/hdf5_writer.hpp"
#include "io/run_pack.hpp"
#include "io/summary_table.hpp"

namespace scl::app {

namespace {

bool same_outcome(const io::SummaryRow& a, const io::SummaryRow& b) {
  auto eq = [](double x, double y) { return x == y || (x != x && y != y); };  // NaN == NaN here
  return a.stabilising == b.stabilising && eq(a.gain_error, b.gain_error) &&
         a.fss_entries == b.fss_entries && eq(a.tracking_rmse, b.tracking_rmse) &&
         a.interventions == b.interventions && a.fss_unfiltered == b.fss_unfiltered &&
         a.fss_certified == b.fss_certified && a.diverged == b.diverged &&
         eq(a.sim_time, b.sim_time) && a.updates_accepted == b.updates_accepted &&
         a.rejected_rank_deficient == b.rejected_rank_deficient &&
         a.rejected_ill_conditioned == b.rejected_ill_conditioned &&
         a.rejected_non_finite == b.rejected_non_finite &&
         a.rejected_singular_huu == b.rejected_singular_huu &&
         a.rejected_indefinite_huu == b.rejected_indefinite_huu &&
         a.filter_approve == b.filter_approve && a.filter_suggest == b.filter_suggest &&
         a.filter_backup == b.filter_backup && a.filter_last_resort == b.filter_last_resort;
}

}  // namespace

void add_merge_command(CLI::App& app, Globals& globals) {
  auto inputs = std::make_shared<std::vector<std::string>>();
  auto out = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("merge", "combine sweep shard outputs into one summary.csv and summary.h5");
  cmd->footer("Example: scl merge sweep/s0 sweep/s1 --out sweep/all (shards of scl sweep --shard i/n)");
  cmd->add_option("inputs", *inputs, "shard directories (or summary.csv files)")->required();
  cmd->add_option("--out", *out, "output directory")->required();
  cmd->callback([inputs, out, &globals]() {
    namespace fs = std::filesystem;
    std::map<std::tuple<std::string, std::uint64_t, int>, io::SummaryRow> rows;
    std::size_t read = 0, verified = 0, unverified = 0, packed = 0;
    // A shard's run pack (scl sweep --pack), opened and verified once: per seed, why it is
    // damaged ("" if not). Null when the shard has none.
    struct VerifiedPack {
      std::unique_ptr<io::RunPack> pack;
      std::vector<std::string> why;
    };
    std::map<std::pair<std::string, std::string>, VerifiedPack> packs;
    const auto pack_of = [&](const fs::path& dir, const std::string& config) -> VerifiedPack& {
      auto [it, fresh] = packs.try_emplace({dir.string(), config});
      if (fresh) {
        const fs::path path = ShardPack::pack_path(dir, config);
        std::error_code ec;
        if (fs::is_regular_file(path, ec)) {
          try {
            it->second.pack = std::make_unique<io::RunPack>(path.string());
          } catch (const RunError& e) {
            throw InputError(std::string(e.what()) + " (rerun the shard: scl sweep --resume --pack)");
          }
          it->second.why = it->second.pack->verify();
        }
      }
      return it->second;
    };
    for (const auto& in : *inputs) {
      const fs::path p = fs::is_directory(in) ? fs::path(in) / "summary.csv" : fs::path(in);
      for (const auto& r : io::read_summary_csv(p.string())) {
        ++read;
        // The run's result file next to a shard's summary.csv, when there: its datasets must
        // match their digest (a damaged result is not merged silently).
        if (fs::is_directory(in) && r.stage == 0) {
          const fs::path file = fs::path(in) / fmt::format("{}-seed{}.h5", r.config, r.seed);
          std::error_code ec;
          if (fs::is_regular_file(file, ec)) {
            const std::string why = io::verify_result(file.string());
            if (why.rfind("no data_sha256", 0) == 0) {
              ++unverified;
            } else if (!why.empty()) {
              throw InputError(fmt::format("{}: {} (rerun it: scl sweep --resume)", file.string(), why));
            } else {
              ++verified;
            }
          } else if (const VerifiedPack& vp = pack_of(in, r.config); vp.pack) {
            // Packed: its stored bytes against the index's sha256 (a packed file's own datasets were
            // digested when it was written and checked when a --resume reused it; scl unpack
            // --verify checks them again).
            if (const io::PackEntry* e = vp.pack->find(r.seed); e != nullptr) {
              const std::string& why = vp.why[static_cast<std::size_t>(e - vp.pack->entries().data())];
              if (!why.empty())
                throw InputError(fmt::format("{}: {} (rerun it: scl sweep --resume --pack)", vp.pack->path(), why));
              ++verified;
              ++packed;
            }
          }
        }
        const auto key = std::make_tuple(r.config, r.seed, r.stage);
        const auto [it, inserted] = rows.emplace(key, r);
        if (!inserted && !same_outcome(it->second, r))
          throw InputError(fmt::format("{}: seed {} stage {} of '{}' disagrees with an earlier shard", p.string(),
                                       r.seed, r.stage, r.config));
      }
    }
    std::vector<io::SummaryRow> table;
    for (const auto& [key, r] : rows) table.push_back(r);
    const std::string csv = (fs::path(*out) / "summary.csv").string();
    const std::string h5 = (fs::path(*out) / "summary.h5").string();
    check_output_file(csv, "");
    check_output_file(h5, "");
    io::ensure_writable(csv);
    // Both or neither: summary.h5 first (libhdf5 can fail building it), then summary.csv; if
    // that fails the new summary.h5 goes too.
    io::write_summary_hdf5(table, h5);
    try {
      io::write_summary_csv(table, csv);
    } catch (...) {
      std::error_code ec;
      fs::remove(h5, ec);
      throw;
    }
    if (!globals.quiet)
      eprint("scl merge: {} rows read, {} unique (config, seed, stage), {} result files verified{}{}; wrote "
             "{}/summary.csv and summary.h5\n",
             read, table.size(), verified, packed > 0 ? fmt::format(" ({} of them packed)", packed) : std::string(),
             unverified > 0 ? fmt::format(" ({} without a digest)", unverified) : std::string(), *out);
    globals.exit_code = kOk;
  });
}

}  // namespace scl::app
