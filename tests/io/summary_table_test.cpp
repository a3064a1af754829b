#include "io/summary_table.hpp"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <vector>
#include <filesystem>
#include <fstream>

#include "common/error.hpp"

using namespace scl;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("scl_summary_test_" + name)).string();
}

}  // namespace

TEST_CASE("summary.csv round-trips every column", "[io]") {
  io::SummaryRow a;
  a.seed = 18446744073709551615ULL;
  a.stage = 2;
  a.stabilising = true;
  a.gain_error = 0.000123456789;
  a.fss_entries = 17;
  a.tracking_rmse = 0.0421;
  a.wall_seconds = 1.5;
  a.interventions = 99;
  a.fss_unfiltered = 5;
  a.fss_certified = 3;
  a.diverged = true;
  a.sim_time = 73.99;
  a.updates_accepted = 40;
  a.rejected_rank_deficient = 1;
  a.rejected_ill_conditioned = 2;
  a.rejected_non_finite = 3;
  a.rejected_singular_huu = 4;
  a.rejected_indefinite_huu = 5;
  a.filter_approve = 4000;
  a.filter_suggest = 60;
  a.filter_backup = 7;
  a.filter_last_resort = 8000000000LL;
  a.config = "safe_curriculum";
  io::SummaryRow b = a;
  b.seed = 2;
  b.stabilising = false;
  b.fss_unfiltered = 0;
  b.fss_certified = 0;
  b.diverged = false;
  b.sim_time = 50.0;
  const std::string path = temp_path("roundtrip.csv");
  io::write_summary_csv({a, b}, path);
  const auto rows = io::read_summary_csv(path);
  std::remove(path.c_str());
  REQUIRE(rows.size() == 2);
  CHECK(rows[0].seed == a.seed);
  CHECK(rows[0].stage == 2);
  CHECK(rows[0].stabilising);
  CHECK(rows[0].gain_error == Approx(a.gain_error).epsilon(1e-9));
  CHECK(rows[0].fss_entries == 17);
  CHECK(rows[0].interventions == 99);
  CHECK(rows[0].fss_unfiltered == 5);
  CHECK(rows[0].fss_certified == 3);
  CHECK(rows[0].diverged);
  CHECK(rows[0].sim_time == Approx(73.99).epsilon(1e-12));
  CHECK(rows[0].updates_accepted == 40);
  CHECK(rows[0].rejected_rank_deficient == 1);
  CHECK(rows[0].rejected_ill_conditioned == 2);
  CHECK(rows[0].rejected_non_finite == 3);
  CHECK(rows[0].rejected_singular_huu == 4);
  CHECK(rows[0].rejected_indefinite_huu == 5);
  CHECK(rows[0].filter_approve == 4000);
  CHECK(rows[0].filter_suggest == 60);
  CHECK(rows[0].filter_backup == 7);
  CHECK(rows[0].filter_last_resort == 8000000000LL);
  CHECK(rows[0].config == "safe_curriculum");
  CHECK_FALSE(rows[1].diverged);
  CHECK(rows[1].sim_time == 50.0);
  CHECK_FALSE(rows[1].stabilising);
  CHECK(rows[1].fss_certified == 0);
}

TEST_CASE("summary.csv of earlier versions (7, 9, 11 and 13 columns) is read; other widths are not", "[io]") {
  const std::string path = temp_path("legacy.csv");
  {
    std::ofstream f(path);
    f << "seed,stage,stabilising,gain_error,fss_entries,tracking_rmse,wall_seconds,interventions,config\n"
      << "1,0,1,0.5,0,0.1,0.2,4,flat\n"
      << "2,0,0,0.5,3,0.1,0.2\n"
      << "3,0,1,0.5,2,0.1,0.2,4,1,1,flat\n"
      << "4,1,0,0.5,2,0.1,0.2,4,1,1,1,12.5,flat\n";
  }
  const auto rows = io::read_summary_csv(path);
  REQUIRE(rows.size() == 4);
  CHECK(rows[3].diverged);  // the 13-column form of issue 19's first part
  CHECK(rows[3].sim_time == 12.5);
  CHECK(rows[3].config == "flat");
  CHECK(rows[3].updates_accepted == 0);  // not in that form: read as 0
  CHECK(rows[3].filter_approve == 0);
  CHECK(rows[2].fss_certified == 1);
  CHECK_FALSE(rows[2].diverged);  // before the diverged column: unknown, read as 0
  CHECK(rows[2].config == "flat");
  CHECK(rows[0].interventions == 4);
  CHECK(rows[0].config == "flat");
  CHECK(rows[0].fss_certified == 0);
  CHECK(rows[1].fss_entries == 3);
  CHECK(rows[1].config.empty());
  {
    std::ofstream f(path);
    f << io::kSummaryHeader << "\n1,0,1,0.5,0,0.1,0.2,4,1,flat\n";
  }
  CHECK_THROWS_WITH(io::read_summary_csv(path),
                    Catch::Matchers::Contains("expected 24 columns (or 7, 9, 11, 13 or 23 of earlier versions), got 10"));
  {
    std::ofstream f(path);  // one column short of the current form
    f << io::kSummaryHeader << "\n1,0,1,0.5,0,0.1,0.2,4,1,1,0,50,1,0,0,0,0,0,0,0,0,flat\n";
  }
  CHECK_THROWS_WITH(io::read_summary_csv(path), Catch::Matchers::Contains("got 22"));
  std::remove(path.c_str());
}

TEST_CASE("summary.csv cells must be whole numbers; counts are >= 0", "[io]") {
  const std::string header = std::string(io::kSummaryHeader) + "\n";
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"1x,0,1,0.01,0,0.1,0.5,0,0,0,c", ":2: column 1 (seed): expected an integer >= 0, got \"1x\""},
      {"1,0,1,0.01abc,0,0.1,0.5,0,0,0,c", ":2: column 4 (gain_error): expected a number, got \"0.01abc\""},
      {"1,0,1,0.01,-1,0.1,0.5,0,0,0,c", ":2: column 5 (fss_entries): expected an integer >= 0, got \"-1\""},
      {"1,-1,1,0.01,0,0.1,0.5,0,0,0,c", ":2: column 2 (stage)"},
      {"1,0,1,0.01,0,0.1,0.5,0,0,-2,c", ":2: column 10 (fss_certified)"},
      {"1,0,1,0.01,0,0.1,0.5,3,c", ""},  // the nine-column form is still read
  };
  const std::string path = temp_path("garbage.csv");
  for (const auto& [line, expect] : bad) {
    INFO(line);
    std::ofstream(path) << header << line << "\n";
    if (expect.empty()) {
      CHECK(io::read_summary_csv(path).size() == 1);
      continue;
    }
    CHECK_THROWS_WITH(io::read_summary_csv(path), Catch::Matchers::Contains(path + expect));
  }
  // The columns after sim_time are counts too, named in the message.
  const std::string full = "1,0,1,0.01,0,0.1,0.5,0,0,0,0,50,";
  const std::vector<std::pair<std::string, std::string>> counts = {
      {"-1,0,0,0,0,0,0,0,0,0,c", ":2: column 13 (updates_accepted): expected an integer >= 0, got \"-1\""},
      {"0,1.5,0,0,0,0,0,0,0,0,c", ":2: column 14 (rejected_rank_deficient)"},
      {"0,0,0,0,0,x,0,0,0,0,c", ":2: column 18 (rejected_indefinite_H_uu)"},
      {"0,0,0,0,0,0,0,0,0,2e3,c", ":2: column 22 (filter_last_resort)"},
  };
  for (const auto& [tail, expect] : counts) {
    INFO(tail);
    std::ofstream(path) << header << full << tail << "\n";
    CHECK_THROWS_WITH(io::read_summary_csv(path), Catch::Matchers::Contains(path + expect));
  }
  std::ofstream(path) << header << "1,0,1,inf,0,nan,0.5,0,0,0,c\n";
  const auto rows = io::read_summary_csv(path);
  CHECK(std::isinf(rows.at(0).gain_error));
  std::remove(path.c_str());
}
