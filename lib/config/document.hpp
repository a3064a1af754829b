#pragma once
// Internal to lib/config: a YAML document as a plain tree whose every node remembers where it was
// written (file:line:col, or the --set option that produced it). Defaults merging and overrides
// move nodes between places, so the location has to travel with the node, not with the document.
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace scl::config {

/// Where a node was written: "file:line:col" (1-based), or just `source` when line is 0.
struct Mark {
  std::shared_ptr<const std::string> source;
  int line{0};
  int column{0};
  std::string str() const;
};

struct Node {
  enum class Kind { kNull, kScalar, kSequence, kMap };
  Kind kind{Kind::kNull};
  std::string scalar;
  bool plain{true};  ///< unquoted, untagged scalar: may be read as a number or a bool
  /// Sequence items, or map values (then keys[i] is the key of children[i], in file order).
  std::vector<Node> children;
  std::vector<std::string> keys;
  std::vector<Mark> key_marks;
  Mark mark;

  bool is_map() const { return kind == Kind::kMap; }
  /// Value of `key` in a map, or nullptr.
  const Node* find(const std::string& key) const;
  Node* find(const std::string& key);
  /// For messages: "null", "a sequence", "a mapping", or the scalar in double quotes.
  std::string describe() const;
};

/// Parses one YAML document. @throws scl::InputError "source:line:col: ..." on syntax errors,
/// duplicate keys, more than one document or an alias expansion beyond kMaxNodes.
Node parse_document(const std::string& text, const std::string& source);
constexpr std::size_t kMaxNodes = 50000;  ///< ~8 MB of tree; a 63x63 matrix is 4000

/// Applies one "yaml.path=value" override (value parsed as YAML) to `root`. Missing map keys on
/// the path are created; list indices must exist. Nodes written are marked "--set <path>".
/// @throws scl::InputError "--set <path>: ..." on a malformed override or an impossible path.
void apply_override(Node& root, const std::string& assignment);

/// `over` merged onto `base`: maps merge key by key (recursively) unless both have a `type` and
/// they differ; anything else in `over` replaces `base` whole. The result keeps the marks of
/// the nodes it was taken from (the merged map itself takes the mark of `over`).
Node merge(const Node& base, const Node& over);

}  // namespace scl::config
