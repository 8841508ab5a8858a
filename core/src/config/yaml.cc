// YAML text <-> ConfigNode: the parser (yaml-cpp's event stream built into our own tree, with
// 1-based marks, duplicate-key errors and aliases resolved by copy), the block-style emitter used
// by `posevote dump-config`, and `--set` command-line overrides.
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

namespace posevote::config {

namespace {

// Source name of the marks of nodes that come from `--set` overrides.
constexpr const char* kOverrideSource = "--set";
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

// Maps a yaml-cpp mark (0-based) to a SourceMark (1-based) of the text being parsed.
using MarkMapper = std::function<util::SourceMark(const YAML::Mark&)>;

MarkMapper FileMarks(const std::string& file) {
  return [file](const YAML::Mark& mark) {
    if (mark.is_null() || mark.line < 0 || mark.column < 0) return util::SourceMark{file};
    return util::SourceMark{file, mark.line + 1, mark.column + 1};
  };
}

bool IsNullWord(std::string_view text) {
  return text.empty() || text == "~" || text == "null" || text == "Null" || text == "NULL";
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
// Null node when the text holds no document at all.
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

// --- Emitter -------------------------------------------------------------------------------

// The longest key written as an implicit "KEY:" (YAML 1.2 §7.4.2: an implicit key is at most 1024
// Unicode characters; counted here in bytes, with the quotes, to stay safely below).
constexpr std::size_t kMaxImplicitKeyChars = 1000;

// True when `text` written without quotes is read back as the same plain scalar.
bool IsPlainSafe(std::string_view text, bool in_flow) {
  if (text.empty() || text.front() == ' ' || text.back() == ' ') return false;
  for (const char c : text) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return false;
  }
  if (std::string_view("[]{},#&*!|>'\"%@`?:").find(text.front()) != std::string_view::npos) return false;
  // A document that starts with a byte >= 0x80 may read as a byte-order mark (FE FF, FF FE,
  // EF BB BF): yaml-cpp would decode the whole stream as UTF-16 or drop the bytes.
  if (static_cast<unsigned char>(text.front()) >= 0x80) return false;
  if (text.front() == '-' && (text.size() == 1 || text[1] == ' ')) return false;
  if (text.starts_with("---") || text.starts_with("...")) return false;
  if (text.find(": ") != std::string_view::npos || text.find(" #") != std::string_view::npos || text.back() == ':') {
    return false;
  }
  // yaml-cpp 0.7 also stops a flow plain scalar at any '?'.
  return !in_flow || text.find_first_of(",[]{}:#?") == std::string_view::npos;
}

// True when a plain scalar with this text would be typed (number, bool, null) by this module or by
// another YAML reader, so that a quoted string with this text must stay quoted.
bool ReadsTyped(std::string_view text) {
  const ConfigNode plain = ConfigNode::Scalar(std::string(text));
  if (IsNullWord(text) || plain.AsFloat() || plain.AsBool()) return true;
  // Numbers in other notations (0x1F, .5, -.inf, 1_000, 12:30) and the YAML 1.1 words y/n.
  const std::size_t digit = (text.front() == '-' || text.front() == '+' || text.front() == '.') ? 1 : 0;
  if (digit < text.size() && ((text[digit] >= '0' && text[digit] <= '9') || text[digit] == '.')) return true;
  std::string lower(text);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return lower == "y" || lower == "n" || lower == ".inf" || lower == "-.inf" || lower == "+.inf" || lower == ".nan";
}

std::string DoubleQuoted(std::string_view text) {
  std::string out = "\"";
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (u < 0x20 || u == 0x7f) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[u >> 4];
      out += kHex[u & 0xf];
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string ScalarText(const ConfigNode& node, bool in_flow) {
  const std::string& text = node.scalar();
  const bool plain = IsPlainSafe(text, in_flow) && !IsNullWord(text) && !(node.quoted() && ReadsTyped(text));
  return plain ? text : DoubleQuoted(text);
}

std::string KeyText(std::string_view key, bool in_flow) {
  return IsPlainSafe(key, in_flow) && !IsNullWord(key) ? std::string(key) : DoubleQuoted(key);
}

void EmitFlow(const ConfigNode& node, std::string& out) {
  switch (node.type()) {
    case ConfigNode::Type::kNull:
      out += "null";
      return;
    case ConfigNode::Type::kScalar:
      out += ScalarText(node, /*in_flow=*/true);
      return;
    case ConfigNode::Type::kSequence:
      out += '[';
      for (std::size_t i = 0; i < node.items().size(); ++i) {
        if (i > 0) out += ", ";
        EmitFlow(node.items()[i], out);
      }
      out += ']';
      return;
    case ConfigNode::Type::kMap:
      out += '{';
      for (std::size_t i = 0; i < node.entries().size(); ++i) {
        if (i > 0) out += ", ";
        out += KeyText(node.entries()[i].key, /*in_flow=*/true) + ": ";
        EmitFlow(node.entries()[i].value, out);
      }
      out += '}';
      return;
  }
}

// Nodes written on one line in block output: scalars, nulls, empty collections and sequences of scalars.
bool IsFlowValue(const ConfigNode& node) {
  if (node.is_map()) return node.entries().empty();
  if (!node.is_sequence()) return true;
  return std::all_of(node.items().begin(), node.items().end(),
                     [](const ConfigNode& item) { return item.is_scalar() || item.is_null(); });
}

void EmitBlock(const ConfigNode& node, int indent, bool first_line_started, std::string& out);

// Writes a value after "key:" or "- " (`after_dash`), then a newline.
void EmitValue(const ConfigNode& value, int indent, bool after_dash, std::string& out) {
  if (IsFlowValue(value)) {
    if (!after_dash) out += ' ';
    EmitFlow(value, out);
    out += '\n';
  } else if (after_dash) {
    EmitBlock(value, indent + 2, /*first_line_started=*/true, out);
  } else {
    out += '\n';
    EmitBlock(value, indent + 2, /*first_line_started=*/false, out);
  }
}

// A non-empty map or block sequence, its lines indented by `indent`; with `first_line_started`
// its first line continues a "- " already written.
void EmitBlock(const ConfigNode& node, int indent, bool first_line_started, std::string& out) {
  const std::string spaces(static_cast<std::size_t>(indent), ' ');
  if (node.is_map()) {
    for (std::size_t i = 0; i < node.entries().size(); ++i) {
      if (i > 0 || !first_line_started) out += spaces;
      const std::string key = KeyText(node.entries()[i].key, /*in_flow=*/false);
      if (key.size() > kMaxImplicitKeyChars) {
        // YAML limits an implicit key to 1024 characters (yaml-cpp refuses a longer one with
        // "illegal map value"): a longer key is written as an explicit "? KEY" line, then ":".
        out += "? " + key + "\n" + spaces + ":";
      } else {
        out += key + ":";
      }
      EmitValue(node.entries()[i].value, indent, /*after_dash=*/false, out);
    }
    return;
  }
  for (std::size_t i = 0; i < node.items().size(); ++i) {
    if (i > 0 || !first_line_started) out += spaces;
    out += "- ";
    EmitValue(node.items()[i], indent, /*after_dash=*/true, out);
  }
}

// --- Overrides -----------------------------------------------------------------------------

// `--set voter.type=voter/meanshift` on {type: voter/wvwv, params: {top_k: 80}}: the params written
// in the file were meant for the old type, so they are dropped (with a note); params set by
// `--set` overrides stay.
void DropParamsOfReplacedType(ConfigNode& component, const ConfigNode& new_type, const std::string& path,
                              const util::SourceMark& mark, util::Diagnostics& diagnostics) {
  const ConfigNode* old_type = component.Find("type");
  ConfigNode* params = component.FindMutable("params");
  if (old_type == nullptr || !old_type->is_scalar() || !new_type.is_scalar() ||
      old_type->scalar() == new_type.scalar() || params == nullptr || !params->is_map()) {
    return;
  }
  std::vector<std::string> dropped;
  std::erase_if(params->mutable_entries(), [&](const ConfigEntry& entry) {
    if (entry.key_mark.file == kOverrideSource) return false;
    dropped.push_back(entry.key);
    return true;
  });
  if (dropped.empty()) return;
  diagnostics.Note(mark, ChildPath(path, "params"),
                   "dropped " + util::Join(dropped, ", ") + " (written for '" + old_type->scalar() +
                       "'): the type is now '" + new_type.scalar() + "'");
}

}  // namespace

std::optional<ConfigNode> ParseYamlString(std::string_view text, const std::string& source_name,
                                          util::Diagnostics& diagnostics) {
  std::optional<ConfigNode> root = ParseDocument(text, FileMarks(source_name), "", diagnostics);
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

std::string EmitYamlInline(const ConfigNode& node) {
  std::string out;
  EmitFlow(node, out);
  return out;
}

std::string EmitYaml(const ConfigNode& node) {
  std::string out;
  if (IsFlowValue(node)) {
    EmitFlow(node, out);
    out += '\n';
  } else {
    EmitBlock(node, 0, /*first_line_started=*/false, out);
  }
  return out;
}

bool ApplyOverride(ConfigNode& root, std::string_view assignment, int index, util::Diagnostics& diagnostics) {
  const auto at = [index](std::size_t offset) {
    return util::SourceMark{kOverrideSource, index, static_cast<int>(offset) + 1};
  };
  const std::string quoted_assignment = "'" + std::string(assignment) + "'";
  const std::size_t equals = assignment.find('=');
  if (equals == std::string_view::npos) {
    diagnostics.Error(at(0), "",
                      "malformed override " + quoted_assignment + ": expected key=value, e.g. voter.params.top_k=40");
    return false;
  }
  const std::string key(assignment.substr(0, equals));
  if (key.empty()) {
    diagnostics.Error(at(0), "", "malformed override " + quoted_assignment + ": the key before '=' is empty");
    return false;
  }
  const std::vector<std::string> segments = util::Split(key, '.');
  std::vector<std::size_t> offsets;
  for (std::size_t i = 0, offset = 0; i < segments.size(); offset += segments[i].size() + 1, ++i) {
    if (segments[i].empty()) {
      diagnostics.Error(at(offset), "",
                        "malformed override " + quoted_assignment + ": empty path segment in '" + key + "'");
      return false;
    }
    offsets.push_back(offset);
  }

  const std::size_t value_offset = equals + 1;
  const MarkMapper to_mark = [index, value_offset](const YAML::Mark& mark) {
    if (mark.is_null() || mark.line < 0 || mark.column < 0) return util::SourceMark{kOverrideSource, index, 0};
    const int column = mark.column + (mark.line == 0 ? static_cast<int>(value_offset) : 0);
    return util::SourceMark{kOverrideSource, index, column + 1};
  };
  std::optional<ConfigNode> value = ParseDocument(assignment.substr(value_offset), to_mark, key, diagnostics);
  if (!value) return false;
  if (value->is_null() && value->mark().file.empty()) value->set_mark(at(value_offset));

  if (!root.is_null() && !root.is_map()) {
    diagnostics.Error(
        at(0), key,
        "cannot apply override: the config is a " + std::string(ConfigNode::TypeName(root.type())) + ", not a map");
    return false;
  }
  // Edits a copy, so that a failed override leaves `root` as it was.
  ConfigNode updated = root.is_null() ? ConfigNode::Map(root.mark()) : root;
  ConfigNode* node = &updated;
  std::string walked;
  for (std::size_t i = 0; i + 1 < segments.size(); ++i) {
    walked = ChildPath(walked, segments[i]);
    ConfigNode* child = node->FindMutable(segments[i]);
    if (child == nullptr) {
      node->Set(segments[i], ConfigNode::Map(at(offsets[i])), at(offsets[i]));
      child = node->FindMutable(segments[i]);
    } else if (child->is_null()) {
      *child = ConfigNode::Map(at(offsets[i]));
    } else if (child->is_scalar() && child->scalar().find('/') != std::string::npos &&
               (segments[i + 1] == "type" || segments[i + 1] == "params")) {
      // A component written as a bare name (`voter: voter/wvwv`) takes `voter.params.x=...` too.
      ConfigNode component = ConfigNode::Map(child->mark());
      component.Set("type", *child, child->mark());
      *child = std::move(component);
    } else if (!child->is_map()) {
      diagnostics.Error(at(offsets[i]), walked,
                        "cannot set '" + key + "': '" + walked + "' is a " +
                            std::string(ConfigNode::TypeName(child->type())) + " (at " + child->mark().ToString() +
                            "), not a map");
      return false;
    }
    node = child;
  }
  const std::size_t last = segments.size() - 1;
  if (segments[last] == "type") DropParamsOfReplacedType(*node, *value, walked, at(offsets[last]), diagnostics);
  node->Set(segments[last], std::move(*value), at(offsets[last]));
  root = std::move(updated);
  return true;
}

}  // namespace posevote::config
