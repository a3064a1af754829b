// Every file in tests/data/bad/ must be rejected with an InputError containing the text of its
// first line, "# expect: <text>", quickly (a bad size must be caught before anything is built).
#include <catch2/catch.hpp>
#include <chrono>
#include <string>

#include "bad_corpus.hpp"
#include "common/error.hpp"
#include "config/loader.hpp"

TEST_CASE("every bad config is rejected with the expected message") {
  constexpr double kMaxSecondsPerFile = 1.0;
  const auto corpus = scl::test::bad_corpus(SCL_SOURCE_DIR);
  CHECK(corpus.size() >= 40);
  for (const auto& [file, tagged, expected] : corpus) {
    INFO(file.string());
    REQUIRE(tagged);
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
