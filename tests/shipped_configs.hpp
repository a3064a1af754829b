#pragma once
// The configs shipped in configs/ (SCL_SOURCE_DIR), for the tests that run every one of them.
#include <algorithm>
#include <filesystem>
#include <vector>

namespace scl_test {

/// Every configs/**/*.yaml, sorted by path.
inline std::vector<std::filesystem::path> shipped_configs() {
  namespace fs = std::filesystem;
  std::vector<fs::path> configs;
  for (const auto& e : fs::recursive_directory_iterator(fs::path(SCL_SOURCE_DIR) / "configs"))
    if (e.path().extension() == ".yaml") configs.push_back(e.path());
  std::sort(configs.begin(), configs.end());
  return configs;
}

}  // namespace scl_test
