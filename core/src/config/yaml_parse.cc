// YAML text -> ConfigNode: yaml-cpp's event stream built into our own tree, with 1-based marks,
// duplicate-key errors, nesting and alias limits, and aliases resolved by copy.
#include <yaml-cpp/depthguard.h>
#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/exceptions.h>
#include <yaml-cpp/mark.h>
#include <yaml-cpp/parser.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <new>
#include <sstream>
#include <system_error>
#include <unordered_map>

#include "posevote/config/node.h"
#include "posevote/util/strings.h"

#include "yaml_internal.h"

namespace posevote::config {

using internal::IsNullWord;
using internal::MarkMapper;

namespace {

// Expanding aliases copies nodes; this cap keeps a "billion laughs" document from exhausting memory.
constexpr std::size_t kMaxAliasNodes = std::size_t{1} << 16;
constexpr const char* kStringTag = "tag:yaml.org,2002:str";
// Maps and sequences nested deeper than this are refused. A config nests a few levels; the cap
// keeps every recursive walk of the tree (emitting, resolving, destroying) and yaml-cpp's own
// recursive descent (one C++ call chain per level, refused by yaml-cpp only at 2000 levels with
// the message "bad file") far from the stack's end.
constexpr std::size_t kMaxNestingDepth = 256;
// Maps with at least this many entries find duplicate keys through a hash index, not a scan.
constexpr std::size_t kIndexedMapSize = 16;

// Thrown from the event handler through yaml-cpp's parser (which is exception-safe: it throws
// its own exceptions from the same places) to stop at the first level too deep.
struct NestingTooDeep {
  util::SourceMark mark;
};


MarkMapper FileMarks(const std::string& file) {
  return [file](const YAML::Mark& mark) {
    if (mark.is_null() || mark.line < 0 || mark.column < 0) return util::SourceMark{file};
    return util::SourceMark{file, mark.line + 1, mark.column + 1};
  };
}

// Builds the first document of an event stream into a ConfigNode. Later documents are only
// counted. Problems go to diagnostics; the caller tells success by their count.
class TreeBuilder : public YAML::EventHandler {
 public:
  TreeBuilder(MarkMapper to_mark, std::string root_path, util::Diagnostics& diagnostics)
      : to_mark_(std::move(to_mark)), root_path_(std::move(root_path)), diagnostics_(diagnostics) {}

  int num_documents() const { return num_documents_; }
  const util::SourceMark& second_document_mark() const { return second_document_mark_; }
  // The root of the first document; Null when the stream held none.
  ConfigNode TakeRoot() { return root_ ? std::move(*root_) : ConfigNode::Null(); }

  void OnDocumentStart(const YAML::Mark& mark) override {
    ++num_documents_;
    if (num_documents_ == 2) second_document_mark_ = to_mark_(mark);
  }
  void OnDocumentEnd() override {}

  void OnNull(const YAML::Mark& mark, YAML::anchor_t anchor) override {
    if (!Active()) return;
    NameAnchor(anchor);
    Complete(ConfigNode::Null(to_mark_(mark)), 1, 0, anchor);
  }

  void OnAlias(const YAML::Mark& mark, YAML::anchor_t anchor) override {
    if (!Active()) return;
    const util::SourceMark where = to_mark_(mark);
    auto it = anchors_.find(anchor);
    if (it == anchors_.end()) {
      auto name = anchor_names_.find(anchor);
      diagnostics_.Error(where, PathOfNext(),
                         "alias" + (name == anchor_names_.end() ? std::string() : " '*" + name->second + "'") +
                             " refers to a node that contains it (recursive aliases are not supported)");
      Complete(ConfigNode::Null(where), 1, 0, YAML::NullAnchor);
      return;
    }
    const auto& [node, size, height] = it->second;
    if (stack_.size() + height > kMaxNestingDepth) {
      auto name = anchor_names_.find(anchor);
      diagnostics_.Error(where, PathOfNext(),
                         "alias" + (name == anchor_names_.end() ? std::string() : " '*" + name->second + "'") +
                             " would nest maps and sequences deeper than " + std::to_string(kMaxNestingDepth) +
                             " levels here");
      Complete(ConfigNode::Null(where), 1, 0, YAML::NullAnchor);
      return;
    }
    if (num_alias_nodes_ + size > kMaxAliasNodes) {
      if (!too_many_alias_nodes_) {
        diagnostics_.Error(where, PathOfNext(),
                           "aliases expand to more than " + std::to_string(kMaxAliasNodes) + " nodes");
      }
      too_many_alias_nodes_ = true;
      Complete(ConfigNode::Null(where), 1, 0, YAML::NullAnchor);
      return;
    }
    num_alias_nodes_ += size;
    ConfigNode copy = node;
    copy.set_mark(where);
    Complete(std::move(copy), size, height, YAML::NullAnchor);
  }

  void OnScalar(const YAML::Mark& mark, const std::string& tag, YAML::anchor_t anchor,
                const std::string& value) override {
    if (!Active()) return;
    NameAnchor(anchor);
    // yaml-cpp tags quoted and block scalars "!", plain ones "?"; an explicit !!str also means a string.
    const bool quoted = tag == "!" || tag == kStringTag;
    if (!quoted && IsNullWord(value)) {
      Complete(ConfigNode::Null(to_mark_(mark)), 1, 0, anchor);
    } else {
      Complete(ConfigNode::Scalar(value, to_mark_(mark), quoted), 1, 0, anchor);
    }
  }

  void OnSequenceStart(const YAML::Mark& mark, const std::string& /*tag*/, YAML::anchor_t anchor,
                       YAML::EmitterStyle::value /*style*/) override {
    if (Active()) Open(ConfigNode::Sequence(to_mark_(mark)), anchor);
  }
  void OnSequenceEnd() override {
    if (Active()) Close();
  }
  void OnMapStart(const YAML::Mark& mark, const std::string& /*tag*/, YAML::anchor_t anchor,
                  YAML::EmitterStyle::value /*style*/) override {
    if (Active()) Open(ConfigNode::Map(to_mark_(mark)), anchor);
  }
  void OnMapEnd() override {
    if (Active()) Close();
  }
  void OnAnchor(const YAML::Mark& /*mark*/, const std::string& anchor_name) override {
    pending_anchor_name_ = anchor_name;
  }

 private:
  // A sequence or map whose end event has not come yet.
  struct Frame {
    ConfigNode node;
    YAML::anchor_t anchor = YAML::NullAnchor;
    std::string path;
    std::size_t size = 1;    // nodes in this subtree, for the alias cap
    std::size_t height = 1;  // levels of maps and sequences in this subtree, itself included
    // Maps: whether the key of the next value has been read, and that key (when it was a scalar).
    bool has_key = false;
    bool key_is_scalar = false;
    std::string key;
    util::SourceMark key_mark;
    // Maps of kIndexedMapSize entries or more: key → position in node.entries(), so that the
    // duplicate check costs O(1) per key instead of a scan (a scan made a map of n keys O(n²):
    // 43 s for 160 000 keys).
    std::unordered_map<std::string, std::size_t> key_index;
  };

  bool Active() const { return num_documents_ == 1; }

  void NameAnchor(YAML::anchor_t anchor) {
    if (anchor != YAML::NullAnchor && !pending_anchor_name_.empty()) anchor_names_[anchor] = pending_anchor_name_;
    pending_anchor_name_.clear();
  }

  // Dotted path of the node that completes next.
  std::string PathOfNext() const {
    if (stack_.empty()) return root_path_;
    const Frame& top = stack_.back();
    if (top.node.is_sequence()) return ItemPath(top.path, top.node.items().size());
    return top.has_key && top.key_is_scalar ? ChildPath(top.path, top.key) : top.path;
  }

  void Open(ConfigNode node, YAML::anchor_t anchor) {
    NameAnchor(anchor);
    if (stack_.size() >= kMaxNestingDepth) throw NestingTooDeep{node.mark()};
    Frame frame;
    frame.path = PathOfNext();
    frame.node = std::move(node);
    frame.anchor = anchor;
    stack_.push_back(std::move(frame));
  }

  void Close() {
    Frame frame = std::move(stack_.back());
    stack_.pop_back();
    Complete(std::move(frame.node), frame.size, frame.height, frame.anchor);
  }

  // The first entry of `top` (a map) with key `key`, or nullptr.
  static const ConfigEntry* FindEntry(Frame& top, const std::string& key) {
    std::vector<ConfigEntry>& entries = top.node.mutable_entries();
    if (entries.size() < kIndexedMapSize) {
      for (const ConfigEntry& entry : entries) {
        if (entry.key == key) return &entry;
      }
      return nullptr;
    }
    if (top.key_index.empty()) {
      top.key_index.reserve(2 * entries.size());
      for (std::size_t i = 0; i < entries.size(); ++i) top.key_index.emplace(entries[i].key, i);
    }
    const auto it = top.key_index.find(key);
    return it == top.key_index.end() ? nullptr : &entries[it->second];
  }

  // Hands a finished node to its parent: the root, a sequence item, a map key or a map value.
  // `height`: levels of maps and sequences in `node` (0 for a scalar or null).
  void Complete(ConfigNode node, std::size_t size, std::size_t height, YAML::anchor_t anchor) {
    if (anchor != YAML::NullAnchor) anchors_[anchor] = {node, size, height};
    if (stack_.empty()) {
      root_ = std::move(node);
      return;
    }
    Frame& top = stack_.back();
    top.size += size;
    top.height = std::max(top.height, height + 1);
    if (top.node.is_sequence()) {
      top.node.Append(std::move(node));
      return;
    }
    if (!top.has_key) {
      top.has_key = true;
      top.key_is_scalar = node.is_scalar();
      if (top.key_is_scalar) {
        top.key = node.scalar();
        top.key_mark = node.mark();
      } else {
        diagnostics_.Error(node.mark(), top.path,
                           node.is_null()
                               ? "a map key is empty"
                               : "map keys must be scalars, got a " + std::string(ConfigNode::TypeName(node.type())));
      }
      return;
    }
    top.has_key = false;
    if (!top.key_is_scalar) return;
    if (const ConfigEntry* first = FindEntry(top, top.key)) {
      diagnostics_.Error(top.key_mark, ChildPath(top.path, top.key),
                         "duplicate key '" + top.key + "' (first defined at " + first->key_mark.ToString() + ")");
      return;
    }
    std::vector<ConfigEntry>& entries = top.node.mutable_entries();
    if (!top.key_index.empty()) top.key_index.emplace(top.key, entries.size());
    entries.push_back({std::move(top.key), top.key_mark, std::move(node)});
  }

  MarkMapper to_mark_;
  std::string root_path_;
  util::Diagnostics& diagnostics_;
  int num_documents_ = 0;
  util::SourceMark second_document_mark_;
  std::vector<Frame> stack_;
  std::optional<ConfigNode> root_;
  struct Anchored {
    ConfigNode node;
    std::size_t size = 1;
    std::size_t height = 0;
  };
  std::map<YAML::anchor_t, Anchored> anchors_;
  std::map<YAML::anchor_t, std::string> anchor_names_;
  std::string pending_anchor_name_;
  std::size_t num_alias_nodes_ = 0;
  bool too_many_alias_nodes_ = false;
};

// Parses one YAML document. Returns nullopt when errors were reported (under `root_path`), and a

}  // namespace

namespace internal {

bool IsNullWord(std::string_view text) {
  return text.empty() || text == "~" || text == "null" || text == "Null" || text == "NULL";
}

std::optional<ConfigNode> ParseDocument(std::string_view text, const MarkMapper& to_mark, const std::string& root_path,
                                        util::Diagnostics& diagnostics) {
  const std::size_t errors_before = diagnostics.num_errors();
  std::istringstream stream{std::string(text)};
  TreeBuilder builder(to_mark, root_path, diagnostics);
  try {
    YAML::Parser parser(stream);
    // A second document is only counted (and reported below).
    if (parser.HandleNextDocument(builder)) parser.HandleNextDocument(builder);
  } catch (const NestingTooDeep& e) {
    // The dotted path of a node 256 levels down would be longer than the message: the mark says where.
    diagnostics.Error(e.mark, root_path,
                      "maps and sequences nested deeper than " + std::to_string(kMaxNestingDepth) +
                          " levels (the limit of a config)");
  } catch (const YAML::DeepRecursion& e) {
    // Not reached while kMaxNestingDepth is below yaml-cpp's own limit; its message is "bad file".
    diagnostics.Error(
        to_mark(e.mark), root_path,
        "invalid YAML: nested deeper than the YAML parser's limit of " + std::to_string(e.depth()) + " levels");
  } catch (const YAML::ParserException& e) {
    diagnostics.Error(to_mark(e.mark), root_path, "invalid YAML: " + e.msg);
  } catch (const YAML::Exception& e) {
    diagnostics.Error(to_mark(e.mark), root_path, "invalid YAML: " + e.msg);
  } catch (const std::bad_alloc&) {
    diagnostics.Error(to_mark(YAML::Mark::null_mark()), root_path, "out of memory while parsing the YAML text");
  }
  if (builder.num_documents() > 1) {
    diagnostics.Error(builder.second_document_mark(), root_path,
                      "a second YAML document starts here; a config holds exactly one");
  }
  if (diagnostics.num_errors() > errors_before) return std::nullopt;
  return builder.TakeRoot();
}

}  // namespace internal

std::optional<ConfigNode> ParseYamlString(std::string_view text, const std::string& source_name,
                                          util::Diagnostics& diagnostics) {
  std::optional<ConfigNode> root = internal::ParseDocument(text, FileMarks(source_name), "", diagnostics);
  if (root && root->is_null()) {
    diagnostics.Error(util::SourceMark{source_name}, "", "file is empty");
    return std::nullopt;
  }
  return root;
}

std::optional<ConfigNode> ParseYamlFile(const std::string& path, util::Diagnostics& diagnostics) {
  const auto os_reason = [] { return std::error_code(errno, std::generic_category()).message(); };
  errno = 0;
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (file == nullptr) {
    diagnostics.Error(util::SourceMark{path}, "", "cannot open file: " + os_reason());
    return std::nullopt;
  }
  std::string text;
  char buffer[1 << 16];
  std::size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) text.append(buffer, n);
  if (std::ferror(file.get()) != 0) {
    diagnostics.Error(util::SourceMark{path}, "", "cannot read file: " + os_reason());
    return std::nullopt;
  }
  return ParseYamlString(text, path, diagnostics);
}

}  // namespace posevote::config
