// libFuzzer target: bytes -> scl::config::load_string. The loader's contract (loader.hpp) is that
// bad input throws scl::InputError; any other exception, a crash or a sanitizer report is a bug.
//
// Lines of the input that start with "#set " are also passed as --set overrides (the rest of
// the line, e.g. "#set stages[0].dt=0.1"); YAML sees them as comments, so one input exercises
// both the document and the override path.
//
// Oracle beyond "no crash": for an accepted config, the resolved YAML (to_yaml) must load again
// and resolve to the same text (loader.hpp: "load_string(to_yaml(s)) gives a spec equal to s").
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "config/loader.hpp"

namespace {

std::vector<std::string> overrides_of(const std::string& text) {
  std::vector<std::string> out;
  static const std::string kTag = "#set ";
  std::size_t pos = 0;
  while (pos < text.size() && out.size() < 8) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    if (text.compare(pos, kTag.size(), kTag) == 0)
      out.push_back(text.substr(pos + kTag.size(), end - pos - kTag.size()));
    pos = end + 1;
  }
  return out;
}

[[noreturn]] void bug(const char* what, const std::string& a, const std::string& b = {}) {
  std::fprintf(stderr, "fuzz_config: %s\n--- first ---\n%s\n--- second ---\n%s\n", what,
               a.c_str(), b.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  scl::experiment::RunSpec spec;
  try {
    spec = scl::config::load_string(text, "fuzz.yaml", overrides_of(text));
  } catch (const scl::InputError&) {
    return 0;  // rejected: the contract
  }
  // Accepted: the resolved form must be a fixed point.
  std::string again;
  try {
    again = scl::config::load_string(spec.resolved_yaml, "resolved.yaml").resolved_yaml;
  } catch (const scl::InputError& e) {
    bug("the resolved config of an accepted input is rejected", spec.resolved_yaml, e.what());
  }
  if (again != spec.resolved_yaml) bug("to_yaml is not a fixed point", spec.resolved_yaml, again);
  return 0;
}
