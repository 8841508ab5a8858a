// Private helpers of the io module for JSON input files: parsing with line:column errors, and a
// checker that reads typed values and records one FileProblem per malformed value, keyed by the
// value's path (`"12"[0].cam_R_m2c`).
#pragma once

#include <cstddef>
#include <filesystem>
#include <new>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "posevote/util/status.h"
#include "text_file.h"

namespace posevote::io::internal {

// Parses JSON text; `file` names it in problems. Problems: kParseError (with line:column) for
// empty text or invalid JSON, and (without a position) for a number too large for a double;
// kResourceExhausted when the document does not fit in memory (std::bad_alloc caught).
Checked<nlohmann::json> ParseJsonText(std::string_view bytes, const std::string& file);
// Reads and parses a JSON file. Problems: those of ReadFileBytes and ParseJsonText.
Checked<nlohmann::json> LoadJsonFile(const std::filesystem::path& path);

// kResourceExhausted naming `file`: "out of memory DOING".
FileProblem OutOfMemory(const std::string& file, const std::string& doing);

// `read()` (a util::Result or util::Status), with a std::bad_alloc it throws (reading what a
// file describes: vectors of entries, strings) turned into OutOfMemory(file, doing).
template <typename Read>
auto CatchOutOfMemory(const std::string& file, const char* doing, Read&& read) -> decltype(read()) {
  try {
    return read();
  } catch (const std::bad_alloc&) {
    return OutOfMemory(file, doing).ToStatus();
  }
}

// The path of a JSON value, built on the stack and turned into text only for a message (a
// dataset's 100k entries are read without building a string per value). A path refers to its
// parent and to the names it was given: use it only while they live (within one call chain).
//   root.Member("fx")                      fx            (root: a KeyPath variable)
//   image.Index(0).Member("cam_R_m2c")     "12"[0].cam_R_m2c   (image = KeyPath::Quoted("12"))
class KeyPath {
 public:
  KeyPath() = default;  // the document itself: ""
  static KeyPath Quoted(std::string_view name) { return {nullptr, name, 0, Kind::kQuoted}; }
  KeyPath Member(std::string_view name) const& { return {this, name, 0, Kind::kMember}; }
  KeyPath Index(std::size_t index) const& { return {this, {}, index, Kind::kIndex}; }
  // A temporary parent would dangle once the statement ends.
  KeyPath Member(std::string_view name) const&& = delete;
  KeyPath Index(std::size_t index) const&& = delete;
  std::string ToString() const;

 private:
  enum class Kind { kRoot, kMember, kQuoted, kIndex };
  KeyPath(const KeyPath* parent, std::string_view name, std::size_t index, Kind kind)
      : parent_(parent), name_(name), index_(index), kind_(kind) {}
  const KeyPath* parent_ = nullptr;
  std::string_view name_;
  std::size_t index_ = 0;
  Kind kind_ = Kind::kRoot;
};

// "an integer", "a string", "an array of 3", ... for messages.
std::string DescribeJson(const nlohmann::json& value);

// Reads typed values out of one file's JSON; every failed read appends a FileProblem.
class JsonChecker {
 public:
  JsonChecker(std::string file, std::vector<FileProblem>& problems) : file_(std::move(file)), problems_(problems) {}

  const std::string& file() const { return file_; }
  void Fail(const KeyPath& key, std::string message, util::StatusCode code = util::StatusCode::kParseError) const;

  bool IsObject(const nlohmann::json& value, const KeyPath& key) const;
  bool IsArray(const nlohmann::json& value, const KeyPath& key) const;
  // The member `name` of `object` (which must be an object), or nullptr; a missing member is a
  // problem only when `required`.
  const nlohmann::json* Member(const nlohmann::json& object, const KeyPath& key, std::string_view name,
                               bool required) const;
  bool Int(const nlohmann::json& value, const KeyPath& key, int& out) const;
  bool Number(const nlohmann::json& value, const KeyPath& key, double& out) const;
  // An array of exactly `count` numbers (integers).
  bool Numbers(const nlohmann::json& value, const KeyPath& key, std::size_t count, double* out) const;
  bool Ints(const nlohmann::json& value, const KeyPath& key, std::size_t count, int* out) const;

  // Member() + Int()/Number()/Numbers() in one call; false when absent or malformed.
  bool IntMember(const nlohmann::json& object, const KeyPath& key, std::string_view name, int& out) const;
  bool NumberMember(const nlohmann::json& object, const KeyPath& key, std::string_view name, double& out) const;
  bool NumbersMember(const nlohmann::json& object, const KeyPath& key, std::string_view name, std::size_t count,
                     double* out) const;

 private:
  template <typename T>
  bool Array(const nlohmann::json& value, const KeyPath& key, std::size_t count, const char* nouns, T* out) const;

  std::string file_;
  std::vector<FileProblem>& problems_;
};

}  // namespace posevote::io::internal
