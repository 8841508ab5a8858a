#include "json_file.h"

#include <iterator>
#include <limits>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>

namespace posevote::io::internal {

using nlohmann::json;

namespace {

// 1-based (line, column) of byte offset `offset` (0-based) of `text`.
std::pair<int, int> LineColumnAt(std::string_view text, std::size_t offset) {
  std::pair<int, int> mark{1, 1};
  for (std::size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++mark.first;
      mark.second = 1;
    } else {
      ++mark.second;
    }
  }
  return mark;
}

// nlohmann's parse_error text without its "[json.exception.parse_error.101] parse error at
// line L, column C: " prefix (the mark carries the position).
std::string ParseErrorReason(const std::string& what) {
  std::size_t start = what.find("column ");
  if (start != std::string::npos) start = what.find(": ", start);
  if (start == std::string::npos) {
    start = what.find("] ");
    return start == std::string::npos ? what : what.substr(start + 2);
  }
  return "invalid JSON: " + what.substr(start + 2);
}

// Frees the contents of `root` without allocating, leaf by leaf from the end; false (with
// `root` partly freed) when a branch is deeper than kMaxFreeDepth. nlohmann's destructor first
// moves a container's children into a std::vector as large as the widest container, and under
// memory pressure that allocation throws inside the noexcept destructor: std::terminate.
// Each leaf costs a walk from the root, so the depth is capped (BOP files nest 4 levels).
bool FreeWithoutAllocating(json& root) {
  constexpr int kMaxFreeDepth = 64;
  for (;;) {
    json* node = &root;
    for (int depth = 0;; ++depth) {
      if (depth > kMaxFreeDepth) return false;
      if (node->is_array() && !node->empty()) {
        json::array_t& items = node->get_ref<json::array_t&>();
        if (items.back().is_structured() && !items.back().empty()) {
          node = &items.back();
          continue;
        }
        items.pop_back();  // a scalar or an empty container: freed without allocating
        break;
      }
      if (node->is_object() && !node->empty()) {
        json::object_t& members = node->get_ref<json::object_t&>();
        const auto last = std::prev(members.end());
        if (last->second.is_structured() && !last->second.empty()) {
          node = &last->second;
          continue;
        }
        members.erase(last);
        break;
      }
      return true;  // only the root can be a leaf here: everything is freed
    }
  }
}

}  // namespace

Checked<json> ParseJsonText(std::string_view bytes, const std::string& file) {
  if (bytes.find_first_not_of(" \t\r\n") == std::string_view::npos) {
    return FileProblem::At(util::StatusCode::kParseError, file, 0, 0, "", "empty file (expected JSON)");
  }
  // json::parse with the document held here instead of inside json::parse, so that a partial
  // document left by std::bad_alloc can be freed without nlohmann's destructor (see
  // FreeWithoutAllocating).
  auto root = std::make_unique<json>();
  try {
    nlohmann::detail::json_sax_dom_parser<json> builder(*root, /*allow_exceptions_=*/true);
    json::sax_parse(bytes, &builder);
    return std::move(*root);
  } catch (const json::parse_error& error) {
    // error.byte is the 1-based position of the last character read.
    const std::size_t offset = error.byte > 0 ? error.byte - 1 : 0;
    const auto [line, column] = LineColumnAt(bytes, offset);
    return FileProblem::At(util::StatusCode::kParseError, file, line, column, "", ParseErrorReason(error.what()));
  } catch (const json::exception& error) {
    // out_of_range.406 for a number beyond a double ("1e999"); nlohmann gives no position.
    return FileProblem::At(util::StatusCode::kParseError, file, 0, 0, "",
                           "invalid JSON: " + ParseErrorReason(error.what()));
  } catch (const std::bad_alloc&) {
    if (!FreeWithoutAllocating(*root)) (void)root.release();  // too deep to take apart: leaked
    return OutOfMemory(file, "parsing its JSON (" + std::to_string(bytes.size()) + " bytes)");
  }
}

FileProblem OutOfMemory(const std::string& file, const std::string& doing) {
  return FileProblem::At(util::StatusCode::kResourceExhausted, file, 0, 0, "", "out of memory " + doing);
}

Checked<json> LoadJsonFile(const std::filesystem::path& path) {
  Checked<std::string> bytes = ReadFileBytes(path);
  if (!bytes.ok()) return bytes.problem();
  return ParseJsonText(*bytes, path.string());
}

std::string KeyPath::ToString() const {
  std::string text = parent_ == nullptr ? "" : parent_->ToString();
  switch (kind_) {
    case Kind::kRoot:
      break;
    case Kind::kMember:
      text += (text.empty() ? "" : ".") + std::string(name_);
      break;
    case Kind::kQuoted:
      text += "\"" + std::string(name_) + "\"";
      break;
    case Kind::kIndex:
      text += "[" + std::to_string(index_) + "]";
      break;
  }
  return text;
}

std::string DescribeJson(const json& value) {
  switch (value.type()) {
    case json::value_t::null:
      return "null";
    case json::value_t::boolean:
      return "a boolean";
    case json::value_t::string:
      return "a string";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
      return "an integer";
    case json::value_t::number_float:
      return "a number with a fraction";
    case json::value_t::array:
      return "an array of " + std::to_string(value.size());
    case json::value_t::object:
      return "an object";
    default:
      return "an unsupported value";
  }
}

void JsonChecker::Fail(const KeyPath& key, std::string message, util::StatusCode code) const {
  problems_.push_back(FileProblem::At(code, file_, 0, 0, key.ToString(), std::move(message)));
}

bool JsonChecker::IsObject(const json& value, const KeyPath& key) const {
  if (value.is_object()) return true;
  Fail(key, "expected an object, got " + DescribeJson(value));
  return false;
}

bool JsonChecker::IsArray(const json& value, const KeyPath& key) const {
  if (value.is_array()) return true;
  Fail(key, "expected an array, got " + DescribeJson(value));
  return false;
}

const json* JsonChecker::Member(const json& object, const KeyPath& key, std::string_view name, bool required) const {
  if (!IsObject(object, key)) return nullptr;
  const auto it = object.find(name);
  if (it != object.end()) return &*it;
  if (required) Fail(key.Member(name), "required key is missing");
  return nullptr;
}

bool JsonChecker::Int(const json& value, const KeyPath& key, int& out) const {
  if (value.is_number_unsigned()) {
    const auto v = value.get<std::uint64_t>();
    if (v <= static_cast<std::uint64_t>(std::numeric_limits<int>::max())) {
      out = static_cast<int>(v);
      return true;
    }
  } else if (value.is_number_integer()) {
    const auto v = value.get<std::int64_t>();
    if (v >= std::numeric_limits<int>::min() && v <= std::numeric_limits<int>::max()) {
      out = static_cast<int>(v);
      return true;
    }
  } else {
    Fail(key, "expected an integer, got " + DescribeJson(value));
    return false;
  }
  Fail(key, "integer " + value.dump() + " is out of range");
  return false;
}

bool JsonChecker::Number(const json& value, const KeyPath& key, double& out) const {
  if (!value.is_number()) {
    Fail(key, "expected a number, got " + DescribeJson(value));
    return false;
  }
  out = value.get<double>();
  return true;
}

template <typename T>
bool JsonChecker::Array(const json& value, const KeyPath& key, std::size_t count, const char* nouns, T* out) const {
  if (!value.is_array() || value.size() != count) {
    Fail(key, "expected " + std::to_string(count) + " " + nouns + ", got " +
                  (value.is_array() ? std::to_string(value.size()) : DescribeJson(value)));
    return false;
  }
  bool ok = true;
  for (std::size_t i = 0; i < count; ++i) {
    if constexpr (std::is_same_v<T, int>) {
      ok = Int(value[i], key.Index(i), out[i]) && ok;
    } else {
      ok = Number(value[i], key.Index(i), out[i]) && ok;
    }
  }
  return ok;
}

bool JsonChecker::Numbers(const json& value, const KeyPath& key, std::size_t count, double* out) const {
  return Array(value, key, count, "numbers", out);
}

bool JsonChecker::Ints(const json& value, const KeyPath& key, std::size_t count, int* out) const {
  return Array(value, key, count, "integers", out);
}

bool JsonChecker::IntMember(const json& object, const KeyPath& key, std::string_view name, int& out) const {
  const json* member = Member(object, key, name, true);
  return member != nullptr && Int(*member, key.Member(name), out);
}

bool JsonChecker::NumberMember(const json& object, const KeyPath& key, std::string_view name, double& out) const {
  const json* member = Member(object, key, name, true);
  return member != nullptr && Number(*member, key.Member(name), out);
}

bool JsonChecker::NumbersMember(const json& object, const KeyPath& key, std::string_view name, std::size_t count,
                                double* out) const {
  const json* member = Member(object, key, name, true);
  return member != nullptr && Numbers(*member, key.Member(name), count, out);
}

}  // namespace posevote::io::internal
