#pragma once
// YAML config -> validated RunSpec (docs/config-reference.md is the schema). The only module
// that sees yaml-cpp; it never prints.
#include <optional>
#include <string>
#include <vector>

#include "experiment/spec.hpp"

namespace scl::config {

/// What the commands decide about recording (docs/config-reference.md, `record`).
struct LoadOptions {
  /// --record: every stage's level, over the config's `record:`.
  std::optional<experiment::RecordSpec> record;
  /// The level of a stage without `record:` (in the stage or `defaults`): full for scl run,
  /// summary for scl sweep.
  experiment::RecordSpec unset_record;
};

/// The --record option's value: "full", "summary" or "decimated:N" (1 <= N <= 1e8).
/// @throws scl::InputError "--record: expected ..., got ...".
experiment::RecordSpec parse_record_option(const std::string& text);

/// Loads and validates a config file. `overrides` are "yaml.path=value" strings (CLI --set), e.g.
/// "seed=3", "defaults.noise.std=0.0012", "stages[0].duration=10",
/// "stages[1].plant.masses[0].k=2"; the value is parsed as YAML (so "[1,2]" is a list). They are
/// applied in order to the raw document, before `defaults` are merged into the stages; missing
/// mapping keys on the path are created, list indices must exist.
/// Sets RunSpec::name (top-level `name`, else the file stem, else "config"), RunSpec::source
/// (= path) and RunSpec::resolved_yaml (= to_yaml of the result).
/// @throws scl::InputError "file:line:col: yaml.path: what was expected, what was found" (line
///   and column 1-based, of the offending node; for a missing key, of the parent mapping; for a
///   value from an override, "--set <path>" instead of file:line:col), or
///   "path: cannot open config file: <reason>".
experiment::RunSpec load_file(const std::string& path,
                              const std::vector<std::string>& overrides = {},
                              const LoadOptions& options = {});

/// As load_file, for YAML text; `source_name` stands for the file in messages and names.
/// @throws scl::InputError as load_file.
experiment::RunSpec load_string(const std::string& yaml, const std::string& source_name,
                                const std::vector<std::string>& overrides = {},
                                const LoadOptions& options = {});

/// The resolved config in the same schema: every stage complete, defaults merged, every default
/// written explicitly, per-item lists expanded, frequencies in rad/s (`unit: rad/s`). No
/// `defaults` or `description`. `record` is written only when not full (so a full-level result
/// keeps the config text, and config_sha256, of results written before record levels). load_string(to_yaml(s)) gives a spec equal to `s`.
std::string to_yaml(const experiment::RunSpec& spec);

}  // namespace scl::config
