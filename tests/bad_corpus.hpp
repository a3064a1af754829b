#pragma once
// The bad-config corpus, tests/data/bad/*.yaml: each file's first line is
// "# expect: <text>", the text its error message must contain. Shared by the loader test
// (tests/config) and the CLI test (tests/apps).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace scl::test {

struct BadConfig {
  std::filesystem::path file;
  bool tagged{false};    ///< the first line starts with "# expect: "
  std::string expected;  ///< the rest of that line (empty if untagged)
};

/// Every .yaml file of tests/data/bad under `source_dir`, sorted by path.
inline std::vector<BadConfig> bad_corpus(const std::filesystem::path& source_dir) {
  static const std::string kTag = "# expect: ";
  std::vector<BadConfig> out;
  for (const auto& e : std::filesystem::directory_iterator(source_dir / "tests" / "data" / "bad"))
    if (e.path().extension() == ".yaml") out.push_back(BadConfig{e.path(), false, {}});
  std::sort(out.begin(), out.end(), [](const BadConfig& a, const BadConfig& b) { return a.file < b.file; });
  for (BadConfig& c : out) {
    std::ifstream in(c.file);
    std::string first;
    std::getline(in, first);
    c.tagged = first.rfind(kTag, 0) == 0;
    if (c.tagged) c.expected = first.substr(kTag.size());
  }
  return out;
}

}  // namespace scl::test
