// Every file in tests/data/bad/ must be rejected with an InputError containing the text of its
// first line, "# expect: <text>", quickly (a bad size must be caught before anything is built).
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/error.hpp"
#include "config/loader.hpp"

namespace fs = std::filesystem;

TEST_CASE("every bad config is rejected with the expected message") {
  constexpr double kMaxSecondsPerFile = 1.0;
  const fs::path dir = fs::path(SCL_SOURCE_DIR) / "tests" / "data" / "bad";
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().extension() == ".yaml") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  CHECK(files.size() >= 40);
  for (const fs::path& file : files) {
    std::ifstream in(file);
    std::string first;
    std::getline(in, first);
    const std::string tag = "# expect: ";
    INFO(file.string());
    REQUIRE(first.rfind(tag, 0) == 0);
    const std::string expected = first.substr(tag.size());
    REQUIRE_FALSE(expected.empty());
    const auto start = std::chrono::steady_clock::now();
    std::string message;
    try {
      scl::config::load_file(file.string());
    } catch (const scl::InputError& e) {
      message = e.what();
    }
    const std::chrono::duration<double> took = std::chrono::steady_clock::now() - start;
    INFO("message: " << message);
    CHECK_FALSE(message.empty());
    CHECK_THAT(message, Catch::Matchers::Contains(expected));
    CHECK_THAT(message, Catch::Matchers::StartsWith(file.string() + ":"));
    CHECK(took.count() < kMaxSecondsPerFile);
  }
}
