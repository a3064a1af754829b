#include "config/fields.hpp"

#include <fmt/format.h>

#include <cctype>
#include <charconv>
#include <cmath>

#include "common/error.hpp"

namespace scl::config {

void fail_at(const Mark& mark, const std::string& path, const std::string& what) {
  throw InputError(mark.str() + ": " + (path.empty() ? "(top level)" : path) + ": " + what);
}

void Field::fail(const std::string& what) const { fail_at(node->mark, path, what); }

Field Field::child(const std::string& key, const Node& value) const {
  return {&value, path.empty() ? key : path + "." + key};
}

Field Field::item(std::size_t i) const {
  return {&node->children[i], path + "[" + std::to_string(i) + "]"};
}

MapField::MapField(const Field& field, std::initializer_list<const char*> allowed) : field_(field) {
  const Node& n = *field.node;
  if (!n.is_map()) field.fail("expected a mapping, got " + n.describe());
  for (std::size_t i = 0; i < n.keys.size(); ++i) {
    bool known = false;
    for (const char* a : allowed) known = known || n.keys[i] == a;
    if (known) continue;
    std::string list;
    for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
    fail_at(n.key_marks[i], field.child(n.keys[i], n).path, "unknown key (allowed: " + list + ")");
  }
}

std::optional<Field> MapField::get(const char* key) const {
  const Node* v = field_.node->find(key);
  if (v == nullptr) return std::nullopt;
  return field_.child(key, *v);
}

Field MapField::need(const char* key) const {
  if (auto f = get(key)) return *f;
  fail_at(field_.node->mark, field_.child(key, *field_.node).path, "required key is missing");
}

std::string format_number(double v) {
  // Shortest text that reads back exactly: fmt's "{}", or scientific when that is shorter
  // (1e+10 rather than 10000000000).
  std::string best = fmt::format("{}", v);
  for (int digits = 0; digits < 17 && std::isfinite(v); ++digits) {
    const std::string e = fmt::format("{:.{}e}", v, digits);
    double back = 0.0;
    std::from_chars(e.data(), e.data() + e.size(), back);
    if (back != v) continue;
    if (e.size() < best.size()) best = e;
    break;
  }
  return best;
}

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool is_plain_scalar(const Node& n) { return n.kind == Node::Kind::kScalar && n.plain; }

/// The scalar as written, for "got ..." after a rule on the value fails.
std::string written(const Field& f) { return f.node->scalar; }

}  // namespace

double read_number(const Field& f, Sign sign) {
  const Node& n = *f.node;
  if (!is_plain_scalar(n)) f.fail("expected a number, got " + n.describe());
  std::string s = n.scalar;
  const std::string l = lower(s);
  if (l == ".inf" || l == "+.inf" || l == "-.inf" || l == ".nan")
    f.fail("expected a finite number, got " + s);
  const bool chars_ok = !s.empty() && s.find_first_not_of("0123456789.eE+-") == std::string::npos;
  if (!s.empty() && s[0] == '+') s.erase(0, 1);
  double v = 0.0;
  const auto [end, ec] = chars_ok ? std::from_chars(s.data(), s.data() + s.size(), v)
                                  : std::from_chars_result{s.data(), std::errc::invalid_argument};
  if (ec == std::errc::result_out_of_range && end == s.data() + s.size())
    f.fail("expected a finite number, got " + n.scalar + " (out of double range)");
  if (ec != std::errc() || end != s.data() + s.size())
    f.fail("expected a number, got " + n.describe());
  if (sign == Sign::kNonNegative && !(v >= 0.0))
    f.fail("expected a number >= 0, got " + written(f));
  if (sign == Sign::kPositive && !(v > 0.0)) f.fail("expected a number > 0, got " + written(f));
  return v == 0.0 ? 0.0 : v;  // no -0 in the spec
}

std::int64_t read_integer(const Field& f, std::int64_t lo, std::int64_t hi) {
  const Node& n = *f.node;
  const std::string range = hi == INT64_MAX
                                ? ">= " + std::to_string(lo)
                                : "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  std::int64_t v = 0;
  if (is_plain_scalar(n) && n.scalar.find_first_not_of("+-0123456789") == std::string::npos) {
    const char* b = n.scalar.data() + (n.scalar.rfind('+', 0) == 0 ? 1 : 0);
    const char* e = n.scalar.data() + n.scalar.size();
    const auto [end, ec] = std::from_chars(b, e, v);
    if (ec == std::errc::result_out_of_range)
      f.fail("expected an integer " + range + ", got " + n.scalar);
    if (ec != std::errc() || end != e) f.fail("expected an integer, got " + n.describe());
  } else {
    // "1e3" is an integer too; beyond 2^53 a double no longer says which one.
    constexpr double kExact = 9007199254740992.0;
    const double d = read_number(f);
    if (std::floor(d) != d) f.fail("expected an integer, got " + n.scalar);
    if (std::abs(d) > kExact) f.fail("expected an integer " + range + ", got " + n.scalar);
    v = static_cast<std::int64_t>(d);
  }
  if (v < lo || v > hi) f.fail("expected an integer " + range + ", got " + n.scalar);
  return v;
}

bool read_bool(const Field& f) {
  // YAML 1.2 core schema; yes/no/on/off are strings there.
  static const char* const kTrue[] = {"true", "True", "TRUE"};
  static const char* const kFalse[] = {"false", "False", "FALSE"};
  const Node& n = *f.node;
  if (is_plain_scalar(n)) {
    for (const char* t : kTrue)
      if (n.scalar == t) return true;
    for (const char* t : kFalse)
      if (n.scalar == t) return false;
  }
  f.fail("expected true or false, got " + n.describe());
}

std::string read_string(const Field& f) {
  if (f.node->kind != Node::Kind::kScalar) f.fail("expected a string, got " + f.node->describe());
  return f.node->scalar;
}

std::string read_name(const Field& f) {
  std::string s = read_string(f);
  if (s.empty()) f.fail("expected a non-empty name, got \"\"");
  return s;
}

std::size_t read_choice(const Field& f, const std::vector<std::string>& choices) {
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  if (f.node->kind == Node::Kind::kScalar)
    for (std::size_t i = 0; i < choices.size(); ++i)
      if (f.node->scalar == choices[i]) return i;
  f.fail("expected one of " + list + ", got " + f.node->describe());
}

std::vector<Field> read_list(const Field& f, bool non_empty) {
  if (f.node->kind != Node::Kind::kSequence)
    f.fail(std::string("expected a ") + (non_empty ? "non-empty " : "") + "list, got " +
           f.node->describe());
  if (non_empty && f.node->children.empty()) f.fail("expected a non-empty list, got []");
  std::vector<Field> out;
  for (std::size_t i = 0; i < f.node->children.size(); ++i) out.push_back(f.item(i));
  return out;
}

std::vector<std::string> read_names(const Field& f) {
  std::vector<std::string> out;
  for (const Field& item : read_list(f)) {
    out.push_back(read_name(item));
    for (std::size_t j = 0; j + 1 < out.size(); ++j)
      if (out[j] == out.back()) item.fail("duplicate name \"" + out.back() + "\"");
  }
  return out;
}

std::vector<double> read_values(const Field& f, std::size_t count, const std::string& per,
                                Sign sign) {
  if (f.node->kind != Node::Kind::kSequence)
    return std::vector<double>(count, read_number(f, sign));
  const std::vector<Field> items = read_list(f);
  if (items.size() != 1 && items.size() != count)
    f.fail("expected 1 or " + std::to_string(count) + " numbers (one per " + per + "), got " +
           std::to_string(items.size()));
  std::vector<double> out;
  for (const Field& item : items) out.push_back(read_number(item, sign));
  if (out.size() == 1) out.resize(count, out[0]);
  return out;
}

std::pair<double, double> read_range(const Field& f, bool strict) {
  const std::vector<Field> items =
      f.node->kind == Node::Kind::kSequence ? read_list(f) : std::vector<Field>{};
  if (items.size() != 2)
    f.fail("expected a range [lo, hi], got " + (f.node->kind == Node::Kind::kSequence
                                                    ? "a list of " + std::to_string(items.size())
                                                    : f.node->describe()));
  const double lo = read_number(items[0]);
  const double hi = read_number(items[1]);
  if (strict ? !(lo < hi) : !(lo <= hi))
    f.fail(std::string("expected lo ") + (strict ? "<" : "<=") + " hi, got [" + written(items[0]) +
           ", " + written(items[1]) + "]");
  return {lo, hi};
}

Eigen::MatrixXd read_matrix(const Field& f) {
  if (f.node->kind != Node::Kind::kSequence)
    f.fail("expected a matrix (a list of rows), got " + f.node->describe());
  const std::vector<Field> rows = read_list(f);
  Eigen::MatrixXd M;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].node->kind != Node::Kind::kSequence)
      rows[i].fail("expected a matrix row (a list of numbers), got " + rows[i].node->describe());
    const std::vector<Field> cells = read_list(rows[i]);
    if (i == 0)
      M.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cells.size()));
    if (static_cast<Eigen::Index>(cells.size()) != M.cols())
      rows[i].fail("expected " + std::to_string(M.cols()) + " numbers (as many as in row 0), got " +
                   std::to_string(cells.size()));
    for (std::size_t j = 0; j < cells.size(); ++j)
      M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = read_number(cells[j]);
  }
  return M;
}

}  // namespace scl::config
