#include "posevote/config/node.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace posevote::config {

ConfigNode ConfigNode::Null(util::SourceMark mark) {
  ConfigNode n;
  n.mark_ = std::move(mark);
  return n;
}
ConfigNode ConfigNode::Scalar(std::string text, util::SourceMark mark, bool quoted) {
  ConfigNode n;
  n.type_ = Type::kScalar;
  n.scalar_ = std::move(text);
  n.mark_ = std::move(mark);
  n.quoted_ = quoted;
  return n;
}
ConfigNode ConfigNode::Sequence(util::SourceMark mark) {
  ConfigNode n;
  n.type_ = Type::kSequence;
  n.mark_ = std::move(mark);
  return n;
}
ConfigNode ConfigNode::Map(util::SourceMark mark) {
  ConfigNode n;
  n.type_ = Type::kMap;
  n.mark_ = std::move(mark);
  return n;
}

std::string_view ConfigNode::TypeName(Type type) {
  switch (type) {
    case Type::kNull: return "null";
    case Type::kScalar: return "scalar";
    case Type::kSequence: return "sequence";
    case Type::kMap: return "map";
  }
  return "?";
}

const std::string& ConfigNode::scalar() const {
  PV_CHECK_MSG(is_scalar(), "ConfigNode::scalar() on a " << TypeName(type_));
  return scalar_;
}

std::optional<std::int64_t> ConfigNode::AsInt() const {
  if (!is_scalar() || quoted_ || scalar_.empty()) return std::nullopt;
  const char* begin = scalar_.c_str();
  std::size_t i = (scalar_[0] == '-' || scalar_[0] == '+') ? 1 : 0;
  if (i == scalar_.size()) return std::nullopt;
  for (std::size_t j = i; j < scalar_.size(); ++j) {
    if (scalar_[j] < '0' || scalar_[j] > '9') return std::nullopt;
  }
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(begin, &end, 10);
  if (errno == ERANGE || end != begin + scalar_.size()) return std::nullopt;
  return static_cast<std::int64_t>(v);
}

std::optional<double> ConfigNode::AsFloat() const {
  if (!is_scalar() || quoted_ || scalar_.empty()) return std::nullopt;
  // Only plain decimal notation: no hex floats, no inf/nan words.
  for (char c : scalar_) {
    if (!((c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'e' || c == 'E')) return std::nullopt;
  }
  errno = 0;
  const char* begin = scalar_.c_str();
  char* end = nullptr;
  const double v = std::strtod(begin, &end);
  if (errno == ERANGE || end != begin + scalar_.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<bool> ConfigNode::AsBool() const {
  if (!is_scalar() || quoted_) return std::nullopt;
  std::string s = scalar_;
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (s == "true" || s == "yes" || s == "on") return true;
  if (s == "false" || s == "no" || s == "off") return false;
  return std::nullopt;
}

bool ConfigNode::LooksLikeFloat() const { return AsFloat().has_value() && !AsInt().has_value(); }

const std::vector<ConfigNode>& ConfigNode::items() const {
  PV_CHECK_MSG(is_sequence(), "ConfigNode::items() on a " << TypeName(type_));
  return items_;
}
std::vector<ConfigNode>& ConfigNode::mutable_items() {
  PV_CHECK_MSG(is_sequence(), "ConfigNode::mutable_items() on a " << TypeName(type_));
  return items_;
}
void ConfigNode::Append(ConfigNode item) {
  PV_CHECK_MSG(is_sequence(), "ConfigNode::Append() on a " << TypeName(type_));
  items_.push_back(std::move(item));
}

const std::vector<ConfigNode::Entry>& ConfigNode::entries() const {
  PV_CHECK_MSG(is_map(), "ConfigNode::entries() on a " << TypeName(type_));
  return entries_;
}
std::vector<ConfigNode::Entry>& ConfigNode::mutable_entries() {
  PV_CHECK_MSG(is_map(), "ConfigNode::mutable_entries() on a " << TypeName(type_));
  return entries_;
}
const ConfigNode* ConfigNode::Find(std::string_view key) const {
  if (!is_map()) return nullptr;
  for (const Entry& e : entries_) {
    if (e.key == key) return &e.value;
  }
  return nullptr;
}
ConfigNode* ConfigNode::FindMutable(std::string_view key) {
  if (!is_map()) return nullptr;
  for (Entry& e : entries_) {
    if (e.key == key) return &e.value;
  }
  return nullptr;
}
void ConfigNode::Set(std::string key, ConfigNode value, util::SourceMark key_mark) {
  PV_CHECK_MSG(is_map(), "ConfigNode::Set() on a " << TypeName(type_));
  for (Entry& e : entries_) {
    if (e.key == key) {
      e.value = std::move(value);
      if (!key_mark.file.empty()) e.key_mark = std::move(key_mark);
      return;
    }
  }
  entries_.push_back({std::move(key), std::move(key_mark), std::move(value)});
}
bool ConfigNode::Erase(std::string_view key) {
  if (!is_map()) return false;
  auto it = std::find_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.key == key; });
  if (it == entries_.end()) return false;
  entries_.erase(it);
  return true;
}
std::vector<std::string> ConfigNode::Keys() const {
  std::vector<std::string> keys;
  if (!is_map()) return keys;
  for (const Entry& e : entries_) keys.push_back(e.key);
  return keys;
}

std::string ChildPath(std::string_view parent, std::string_view key) {
  std::string path(parent);
  if (!path.empty()) path += '.';
  path += key;
  return path;
}
std::string ItemPath(std::string_view parent, std::size_t index) {
  return std::string(parent) + "[" + std::to_string(index) + "]";
}

}  // namespace posevote::config
