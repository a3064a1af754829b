#include "config/document.hpp"

#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <sstream>

#include "common/error.hpp"

namespace scl::config {

std::string Mark::str() const {
  std::string src = source ? *source : std::string("<config>");
  if (line <= 0) return src;
  return src + ":" + std::to_string(line) + ":" + std::to_string(column);
}

const Node* Node::find(const std::string& key) const {
  for (std::size_t i = 0; i < keys.size(); ++i)
    if (keys[i] == key) return &children[i];
  return nullptr;
}

Node* Node::find(const std::string& key) {
  return const_cast<Node*>(static_cast<const Node*>(this)->find(key));
}

std::string Node::describe() const {
  switch (kind) {
    case Kind::kNull:
      return "null";
    case Kind::kSequence:
      return "a sequence";
    case Kind::kMap:
      return "a mapping";
    case Kind::kScalar:
      break;
  }
  constexpr std::size_t kShown = 40;
  return "\"" + (scalar.size() > kShown ? scalar.substr(0, kShown) + "..." : scalar) + "\"";
}

namespace {

std::string key_path(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

/// The YAML path of a node being converted, as a chain to its parent; spelled out only for
/// messages (building strings for every node would dominate the conversion time).
struct PathLink {
  const PathLink* parent{nullptr};
  const std::string* key{nullptr};  ///< the root's own path if parent is null; null: list item
  std::size_t index{0};
  std::string str() const {
    if (parent == nullptr) return key->empty() ? "(top level)" : *key;
    const std::string p = parent->parent == nullptr && parent->key->empty() ? "" : parent->str();
    return key != nullptr ? key_path(p, *key) : p + "[" + std::to_string(index) + "]";
  }
};

/// Nesting limit of a converted document; the schema needs 7 levels (stages[0].plant.A[i][j]).
constexpr std::size_t kMaxDepth = 128;

/// yaml-cpp node -> Node. Aliases are expanded, so the node count and the depth are capped.
class Converter {
 public:
  /// `with_lines` false: every node gets the bare source (used for --set values).
  Converter(std::string source, bool with_lines)
      : source_(std::make_shared<const std::string>(std::move(source))), with_lines_(with_lines) {}

  Mark mark(const YAML::Mark& m) const {
    if (!with_lines_) return {source_, 0, 0};
    return {source_, m.line < 0 ? 1 : m.line + 1, m.column < 0 ? 1 : m.column + 1};
  }

  Node convert(const YAML::Node& y, const PathLink& path, const Mark& fallback) {
    if (++count_ > kMaxNodes)
      throw InputError(fallback.str() + ": " + path.str() + ": the document has more than " +
                       std::to_string(kMaxNodes) + " nodes (after expanding aliases)");
    Node n;
    // The mark of an empty value is the next token; the key is a better place to point at.
    n.mark = y.IsNull() ? fallback : mark(y.Mark());
    // An alias inside its own anchor (`a: &a [*a]`) is a cycle that expands without end, one
    // level per node, and yaml-cpp's nesting limit does not see it: without this the recursion
    // overflows the stack long before kMaxNodes.
    if (depth_ >= kMaxDepth) {
      std::string where = path.str();
      if (where.size() > 60) where = where.substr(0, 60) + "...";
      throw InputError(n.mark.str() + ": " + where + ": the document nests deeper than " +
                       std::to_string(kMaxDepth) +
                       " levels (after expanding aliases; is an alias inside its own anchor?)");
    }
    const Deeper deeper(depth_);
    switch (y.Type()) {
      case YAML::NodeType::Scalar:
        n.kind = Node::Kind::kScalar;
        n.scalar = y.Scalar();
        n.plain = y.Tag() == "?";
        break;
      case YAML::NodeType::Sequence:
        n.kind = Node::Kind::kSequence;
        for (const auto& item : y)
          n.children.push_back(
              convert(item, {&path, nullptr, n.children.size()}, mark(item.Mark())));
        break;
      case YAML::NodeType::Map:
        n.kind = Node::Kind::kMap;
        for (const auto& kv : y) {
          const Mark km = mark(kv.first.Mark());
          if (!kv.first.IsScalar())
            throw InputError(km.str() + ": " + path.str() + ": expected a plain key, got a " +
                             (kv.first.IsNull() ? "null" : "non-scalar") + " key");
          n.keys.push_back(kv.first.Scalar());
          const PathLink link{&path, &n.keys.back(), 0};
          for (std::size_t i = 0; i + 1 < n.keys.size(); ++i)
            if (n.keys[i] == n.keys.back())
              throw InputError(km.str() + ": " + link.str() + ": duplicate key");
          n.key_marks.push_back(km);
          n.children.push_back(convert(kv.second, link, km));
        }
        break;
      default:
        break;
    }
    return n;
  }

 private:
  struct Deeper {  // one level of recursion, for its lifetime
    explicit Deeper(std::size_t& depth) : depth_(++depth) {}
    ~Deeper() { --depth_; }
    Deeper(const Deeper&) = delete;
    Deeper& operator=(const Deeper&) = delete;
    std::size_t& depth_;
  };

  std::shared_ptr<const std::string> source_;
  bool with_lines_;
  std::size_t count_{0};
  std::size_t depth_{0};
};

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

/// One step of an override path: a map key, or a list index when `key` is empty.
struct PathStep {
  std::string key;
  std::size_t index{0};
};

std::vector<PathStep> parse_path(const std::string& path, const std::string& where) {
  std::vector<PathStep> steps;
  std::size_t i = 0;
  const auto bad = [&]() {
    return InputError(where +
                      ": invalid path (expected keys separated by '.' and list indices like [0])");
  };
  while (i < path.size()) {
    if (path[i] == '[') {
      const std::size_t close = path.find(']', i);
      if (close == std::string::npos || close == i + 1 || close - i > 10) throw bad();
      PathStep s;
      for (std::size_t j = i + 1; j < close; ++j) {
        if (!std::isdigit(static_cast<unsigned char>(path[j]))) throw bad();
        s.index = s.index * 10 + static_cast<std::size_t>(path[j] - '0');
      }
      steps.push_back(s);
      i = close + 1;
    } else {
      if (path[i] == '.') {
        if (steps.empty()) throw bad();
        ++i;
      }
      std::size_t j = i;
      while (j < path.size() && path[j] != '.' && path[j] != '[') ++j;
      if (j == i) throw bad();
      steps.push_back({path.substr(i, j - i), 0});
      i = j;
    }
  }
  if (steps.empty()) throw bad();
  return steps;
}

/// Where each document's root node starts (where the document starts if it has none), from a
/// parse that builds nothing. It replaces YAML::LoadAll, which loops forever, allocating until
/// the process is killed, when the parser stops consuming input, e.g. on a lone "," (yaml-cpp
/// 0.7 and 0.8; jbeder/yaml-cpp#1040, fixed upstream by #1319). A document that starts where the
/// previous one did is that stall.
class DocumentRoots : public YAML::EventHandler {
 public:
  explicit DocumentRoots(const std::string& text) : text_(text) {}
  std::vector<YAML::Mark> roots;

  void OnDocumentStart(const YAML::Mark& mark) override {
    if (started_ && mark.pos == start_.pos) {
      const auto at = static_cast<std::size_t>(mark.pos);
      throw YAML::ParserException(
          mark, at < text_.size() ? "unexpected '" + text_.substr(at, 1) + "'" : "unexpected end");
    }
    started_ = true;
    start_ = mark;
    roots.push_back(mark);
    root_pending_ = true;
  }
  void OnDocumentEnd() override {}
  void OnNull(const YAML::Mark& mark, YAML::anchor_t) override { node(mark); }
  void OnAlias(const YAML::Mark& mark, YAML::anchor_t) override { node(mark); }
  void OnScalar(const YAML::Mark& mark, const std::string&, YAML::anchor_t,
                const std::string&) override {
    node(mark);
  }
  void OnSequenceStart(const YAML::Mark& mark, const std::string&, YAML::anchor_t,
                       YAML::EmitterStyle::value) override {
    node(mark);
  }
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark& mark, const std::string&, YAML::anchor_t,
                  YAML::EmitterStyle::value) override {
    node(mark);
  }
  void OnMapEnd() override {}

 private:
  void node(const YAML::Mark& mark) {
    if (root_pending_) roots.back() = mark;
    root_pending_ = false;
  }
  const std::string& text_;
  YAML::Mark start_;
  bool started_{false};
  bool root_pending_{false};
};

}  // namespace

Node parse_document(const std::string& text, const std::string& source) {
  DocumentRoots docs(text);
  YAML::Node doc;
  try {
    std::istringstream in(text);
    YAML::Parser parser(in);
    while (parser.HandleNextDocument(docs)) {
    }
    if (docs.roots.size() == 1) doc = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    Mark m{std::make_shared<const std::string>(source), e.mark.line + 1, e.mark.column + 1};
    if (e.mark.is_null()) m.line = m.column = 1;
    throw InputError(m.str() + ": YAML syntax error: " + e.msg);
  }
  Converter c(source, true);
  const Mark start = c.mark(YAML::Mark());
  if (docs.roots.size() > 1)
    throw InputError(c.mark(docs.roots[1]).str() + ": expected one YAML document, got " +
                     std::to_string(docs.roots.size()));
  if (docs.roots.empty()) {
    Node empty;
    empty.mark = start;
    return empty;
  }
  const std::string root;
  return c.convert(doc, PathLink{nullptr, &root, 0}, start);
}

void apply_override(Node& root, const std::string& assignment) {
  const std::size_t eq = assignment.find('=');
  const std::string path = trim(assignment.substr(0, eq));
  const std::string where = "--set " + path;
  if (eq == std::string::npos || path.empty())
    throw InputError("--set " + assignment + ": expected yaml.path=value");
  const std::vector<PathStep> steps = parse_path(path, where);

  Node value;
  Converter c(where, false);
  try {
    value = c.convert(YAML::Load(assignment.substr(eq + 1)), PathLink{nullptr, &path, 0},
                      c.mark(YAML::Mark()));
  } catch (const YAML::Exception& e) {
    throw InputError(where + ": cannot parse the value as YAML: " + e.msg);
  }

  Node* cur = &root;
  std::string prefix;
  for (const PathStep& s : steps) {
    const std::string here = prefix.empty() ? "(top level)" : prefix;
    if (!s.key.empty()) {
      if (cur->kind == Node::Kind::kNull) {
        cur->kind = Node::Kind::kMap;
        cur->mark = value.mark;
      }
      if (!cur->is_map())
        throw InputError(where + ": " + here + ": expected a mapping, got " + cur->describe());
      prefix = key_path(prefix, s.key);
      Node* next = cur->find(s.key);
      if (next == nullptr) {
        cur->keys.push_back(s.key);
        cur->key_marks.push_back(value.mark);
        cur->children.emplace_back().mark = value.mark;
        next = &cur->children.back();
      }
      cur = next;
    } else {
      if (cur->kind != Node::Kind::kSequence)
        throw InputError(where + ": " + here + ": expected a sequence, got " + cur->describe());
      if (s.index >= cur->children.size())
        throw InputError(where + ": " + here + ": no item [" + std::to_string(s.index) +
                         "], the list has " + std::to_string(cur->children.size()));
      prefix += "[" + std::to_string(s.index) + "]";
      cur = &cur->children[s.index];
    }
  }
  *cur = std::move(value);
}

Node merge(const Node& base, const Node& over) {
  if (!base.is_map() || !over.is_map()) return over;
  const Node* bt = base.find("type");
  const Node* ot = over.find("type");
  if (bt != nullptr && ot != nullptr &&
      (bt->kind != ot->kind || bt->scalar != ot->scalar || bt->kind != Node::Kind::kScalar))
    return over;
  Node out = base;
  out.mark = over.mark;
  for (std::size_t i = 0; i < over.keys.size(); ++i) {
    std::size_t j = 0;
    while (j < out.keys.size() && out.keys[j] != over.keys[i]) ++j;
    if (j < out.keys.size()) {
      out.children[j] = merge(out.children[j], over.children[i]);
      out.key_marks[j] = over.key_marks[i];
    } else {
      out.keys.push_back(over.keys[i]);
      out.key_marks.push_back(over.key_marks[i]);
      out.children.push_back(over.children[i]);
    }
  }
  return out;
}

}  // namespace scl::config
