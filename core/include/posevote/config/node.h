// ConfigNode: posevote's own YAML tree, with a source mark on every node.
//
// yaml-cpp 0.7 accepts duplicate keys silently and its non-const operator[] inserts, so
// configs are parsed (from yaml-cpp's event stream) into this tree instead: every node keeps
// file:line:column, map entries keep their order, and a duplicate key is an error.
// Scalars stay text; they are typed only when a schema reads them, so that "an int where a
// float is expected" and "a float where an int is expected" can be told apart.
// Value type; not thread-safe for concurrent mutation.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::config {

struct ConfigEntry;

class ConfigNode {
 public:
  enum class Type { kNull, kScalar, kSequence, kMap };

  ConfigNode() = default;
  static ConfigNode Null(util::SourceMark mark = {});
  // `quoted` marks scalars written in quotes: "1" is then a string, never a number.
  static ConfigNode Scalar(std::string text, util::SourceMark mark = {}, bool quoted = false);
  static ConfigNode Sequence(util::SourceMark mark = {});
  static ConfigNode Map(util::SourceMark mark = {});

  Type type() const { return type_; }
  bool is_null() const { return type_ == Type::kNull; }
  bool is_scalar() const { return type_ == Type::kScalar; }
  bool is_sequence() const { return type_ == Type::kSequence; }
  bool is_map() const { return type_ == Type::kMap; }
  // "null", "scalar", "sequence", "map" (used in error messages).
  static std::string_view TypeName(Type type);

  const util::SourceMark& mark() const { return mark_; }
  void set_mark(util::SourceMark mark) { mark_ = std::move(mark); }

  // Scalar access. Only valid for scalars (PV_CHECK).
  const std::string& scalar() const;
  bool quoted() const { return quoted_; }
  // Typed views of a scalar: nullopt when the text is not of that type. AsInt accepts
  // decimal integers only ("3", "-2"); AsFloat accepts any number including ints, ".inf",
  // ".nan" are rejected; AsBool accepts true/false/yes/no/on/off (YAML 1.1 words).
  std::optional<std::int64_t> AsInt() const;
  std::optional<double> AsFloat() const;
  std::optional<bool> AsBool() const;
  // True when the scalar reads as a number but not as an int ("0.5", "1e-3").
  bool LooksLikeFloat() const;

  // Sequence access.
  const std::vector<ConfigNode>& items() const;
  std::vector<ConfigNode>& mutable_items();
  void Append(ConfigNode item);

  // Map access. Entries keep file order.
  using Entry = ConfigEntry;
  const std::vector<Entry>& entries() const;
  std::vector<Entry>& mutable_entries();
  const ConfigNode* Find(std::string_view key) const;
  ConfigNode* FindMutable(std::string_view key);
  // Sets key to value (replacing an existing entry, keeping its position).
  void Set(std::string key, ConfigNode value, util::SourceMark key_mark = {});
  bool Erase(std::string_view key);
  std::vector<std::string> Keys() const;

 private:
  Type type_ = Type::kNull;
  util::SourceMark mark_;
  std::string scalar_;
  bool quoted_ = false;
  std::vector<ConfigNode> items_;
  std::vector<Entry> entries_;
};

// One key: value pair of a map node.
struct ConfigEntry {
  std::string key;
  util::SourceMark key_mark;
  ConfigNode value;
};

// Dotted config paths as diagnostics print them: ChildPath("voter", "params") == "voter.params",
// ChildPath("", "voter") == "voter", ItemPath("fusion", 3) == "fusion[3]".
std::string ChildPath(std::string_view parent, std::string_view key);
std::string ItemPath(std::string_view parent, std::size_t index);

// Parses YAML text into a tree. All problems (syntax errors, duplicate keys, an empty
// document) go to `diagnostics` with file:line:col; returns nullopt when there were errors.
// `source_name` is the file name used in marks. Anchors and aliases are resolved by copy (an
// alias copy is marked where the alias stands); only the first document of a stream is read
// (more than one document is an error). Quoted, block and `!!str` scalars are `quoted`; plain
// `~`, `null`, `Null`, `NULL` and empty values are Null nodes. Keys must be scalars.
std::optional<ConfigNode> ParseYamlString(std::string_view text, const std::string& source_name,
                                          util::Diagnostics& diagnostics);
// Reads and parses a file; a missing, unreadable or empty file is a diagnostic naming it.
std::optional<ConfigNode> ParseYamlFile(const std::string& path, util::Diagnostics& diagnostics);

// One-line flow form of a node ("null", "0.5", "[1, 2]", "{type: solver/kabsch, params: {}}"), quoted
// where needed like EmitYaml; for messages and `posevote plugins --params`.
std::string EmitYamlInline(const ConfigNode& node);

// Emits block-style YAML (maps and sequences of maps in block style, scalar sequences in flow
// style). Scalars that would not read back as the same text are quoted.
std::string EmitYaml(const ConfigNode& node);

// Applies one command-line override "a.b.c=value" to `root` (a map; Null becomes one). `value` is
// parsed as a YAML flow value, so `--set voter.params.top_k=40`, `--set x=[1,2]` and
// `--set voter={type: voter/meanshift}` all work; an empty value sets null. Missing intermediate
// maps are created; stepping into a scalar or sequence is an error, except that a component
// written as a bare name (`voter: voter/wvwv`) turns into {type: voter/wvwv} when the next
// segment is `type` or `params`. Setting `X.type` to another type drops the params of X that
// the file wrote for the old type (a note says which); params set by `--set` stay. Marks of the
// new nodes read "--set:N:COL" where N is `index` (1-based position of the override on the
// command line) and COL the 1-based position in `assignment`. Errors go to diagnostics;
// returns false on error (and leaves `root` unchanged).
bool ApplyOverride(ConfigNode& root, std::string_view assignment, int index, util::Diagnostics& diagnostics);

}  // namespace posevote::config
