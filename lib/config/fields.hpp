#pragma once
// Internal to lib/config: typed, validating readers over the document tree. Every reader takes a
// Field (node + YAML path) and throws scl::InputError "file:line:col: path: expected X, got Y".
#include <Eigen/Dense>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "config/document.hpp"

namespace scl::config {

/// @throws scl::InputError "<mark>: <path>: <what>" (path "" reads "(top level)").
[[noreturn]] void fail_at(const Mark& mark, const std::string& path, const std::string& what);

/// A node and its YAML path, e.g. "stages[1].plant.masses[0].k".
struct Field {
  const Node* node{nullptr};
  std::string path;
  /// @throws scl::InputError "<mark of node>: <path>: <what>".
  [[noreturn]] void fail(const std::string& what) const;
  Field child(const std::string& key, const Node& value) const;
  Field item(std::size_t i) const;
};

/// A mapping whose keys are all checked against `allowed` on construction.
class MapField {
 public:
  MapField(const Field& field, std::initializer_list<const char*> allowed);
  std::optional<Field> get(const char* key) const;
  /// @throws scl::InputError at the mapping's mark if `key` is missing.
  Field need(const char* key) const;
  const Field& field() const { return field_; }

 private:
  Field field_;
};

enum class Sign { kAny, kNonNegative, kPositive };

/// The number as written in the file, for messages ("1e-3", not "0.001000").
std::string format_number(double v);

double read_number(const Field& f, Sign sign = Sign::kAny);
std::int64_t read_integer(const Field& f, std::int64_t lo, std::int64_t hi);
bool read_bool(const Field& f);
/// Any scalar that is not null.
std::string read_string(const Field& f);
/// A non-empty string.
std::string read_name(const Field& f);
/// Index of the string in `choices`.
std::size_t read_choice(const Field& f, const std::vector<std::string>& choices);
/// The items of a sequence; `non_empty` rejects [].
std::vector<Field> read_list(const Field& f, bool non_empty = false);
/// A list of unique names.
std::vector<std::string> read_names(const Field& f);
/// "number or one per <per>": one number (or a one-item list) broadcast to `count`, or exactly
/// `count` numbers.
std::vector<double> read_values(const Field& f, std::size_t count, const std::string& per,
                                Sign sign = Sign::kAny);
/// [lo, hi] with lo <= hi (lo < hi if `strict`).
std::pair<double, double> read_range(const Field& f, bool strict);
/// A list of rows of equal length; [] is a 0x0 matrix.
Eigen::MatrixXd read_matrix(const Field& f);

}  // namespace scl::config
