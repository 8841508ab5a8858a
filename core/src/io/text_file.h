// Private helpers of the io module: reading whole files, describing a problem in one file
// (where, which key, what), and exact decimal text for numbers.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::io::internal {

// One problem found in an input file. `key` is the JSON key path of the offending value
// ("\"12\"[0].cam_R_m2c"), empty for files that have no keys.
struct FileProblem {
  util::StatusCode code = util::StatusCode::kParseError;
  util::SourceMark mark;
  std::string key;
  std::string message;

  // Built member by member (GCC 12 warns falsely on brace-initialised nested strings).
  static FileProblem At(util::StatusCode code, const std::string& file, int line, int column, std::string key,
                        std::string message);

  // "FILE[:LINE[:COL]]: key KEY: MESSAGE" (no "key KEY: " part when the key is empty).
  util::Status ToStatus() const;
  // The same problem as a diagnostic error: path "key KEY".
  void AddTo(util::Diagnostics& diagnostics) const;
};

// A value, or the FileProblem that prevented it. Internal functions return this so that callers
// can report the problem either as a Status (public API) or as a diagnostic (validation).
template <typename T>
class Checked {
 public:
  Checked(T value) : value_(std::move(value)) {}                  // NOLINT(google-explicit-constructor)
  Checked(FileProblem problem) : problem_(std::move(problem)) {}  // NOLINT(google-explicit-constructor)
  bool ok() const { return value_.has_value(); }
  T& value() { return *value_; }
  const T& value() const { return *value_; }
  T* operator->() { return &*value_; }
  T& operator*() { return *value_; }
  const FileProblem& problem() const { return *problem_; }
  util::Status status() const { return ok() ? util::Status::Ok() : problem_->ToStatus(); }

 private:
  std::optional<T> value_;
  std::optional<FileProblem> problem_;
};

// No problem, or the problem.
using MaybeProblem = std::optional<FileProblem>;

// A problem of a file without keys (PLY, CSV, text), at a line (0: none).
inline FileProblem FileError(util::StatusCode code, const std::string& file, int line, std::string message) {
  return FileProblem::At(code, file, line, 0, "", std::move(message));
}

// The whole file as bytes. Problems: kNotFound (no such file), kInvalidArgument (a directory),
// kIoError (it cannot be opened or read).
Checked<std::string> ReadFileBytes(const std::filesystem::path& path);

// The whole file as bytes, refused before it is read when it is larger than `max_bytes`
// (kInvalidArgument "PATH: N bytes, over LIMIT", `limit` naming the limit); otherwise the errors
// of ReadFileBytes.
util::Result<std::vector<std::uint8_t>> ReadFileBytesUpTo(const std::filesystem::path& path, std::uint64_t max_bytes,
                                                          std::string_view limit);

// Writes `bytes` to `path` atomically (util::WriteFileAtomically: a temporary in the same folder,
// flushed, renamed over `path`). Errors: kIoError naming the file and the OS reason.
util::Status WriteFileBytes(const std::filesystem::path& path, std::string_view bytes);

// The lines of `text` split at '\n', a trailing '\r' removed from each. A final line without
// '\n' counts; the empty remainder after a final '\n' does not.
std::vector<std::string_view> SplitLines(std::string_view text);

// Fields separated by runs of spaces or tabs.
std::vector<std::string_view> SplitWhitespace(std::string_view text);

// Shortest decimal text that reads back as exactly `value` ("0.1", "1e-05", "nan", "inf").
std::string FormatDouble(double value);
std::string FormatFloat(float value);

// `value` · 10^exponent10 as decimal text, computed by moving the decimal point of the shortest
// text of `value`, so no rounding happens: ParseScaledDouble(FormatScaledDouble(x, 3), -3) == x
// bit for bit. Used for metres ↔ millimetres at the BOP file boundary.
std::string FormatScaledDouble(double value, int exponent10);

// The whole of `text` as a number (leading '+' allowed; "nan", "inf" accepted), or nullopt.
std::optional<double> ParseDouble(std::string_view text);
// The number `text` · 10^exponent10, rounded once (the decimal point is moved in the text).
std::optional<double> ParseScaledDouble(std::string_view text, int exponent10);
// The whole of `text` as a decimal integer (leading '+' allowed), or nullopt.
std::optional<std::int64_t> ParseInt(std::string_view text);

}  // namespace posevote::io::internal
