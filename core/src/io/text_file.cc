#include "text_file.h"

#include "posevote/util/files.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <new>
#include <system_error>

namespace posevote::io::internal {

FileProblem FileProblem::At(util::StatusCode code, const std::string& file, int line, int column, std::string key,
                            std::string message) {
  FileProblem problem;
  problem.code = code;
  problem.mark.file = file;
  problem.mark.line = line;
  problem.mark.column = column;
  problem.key = std::move(key);
  problem.message = std::move(message);
  return problem;
}

util::Status FileProblem::ToStatus() const {
  std::string text = mark.ToString() + ": ";
  if (!key.empty()) text += "key " + key + ": ";
  return {code, text + message};
}

void FileProblem::AddTo(util::Diagnostics& diagnostics) const {
  diagnostics.Error(mark, key.empty() ? "" : "key " + key, message);
}

namespace {

std::string OsReason(int error) { return std::error_code(error, std::generic_category()).message(); }

using FilePtr = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

}  // namespace

Checked<std::string> ReadFileBytes(const std::filesystem::path& path) {
  const auto problem = [&path](util::StatusCode code, std::string message) {
    return FileProblem::At(code, path.string(), 0, 0, "", std::move(message));
  };
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(status)) return problem(util::StatusCode::kNotFound, "file not found");
  if (std::filesystem::is_directory(status)) return problem(util::StatusCode::kInvalidArgument, "is a directory");
  errno = 0;
  FilePtr file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (file == nullptr) return problem(util::StatusCode::kIoError, "cannot open: " + OsReason(errno));
  std::string bytes;
  char buffer[1 << 16];
  std::size_t n = 0;
  try {
    while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) bytes.append(buffer, n);
  } catch (const std::bad_alloc&) {
    const std::size_t read = bytes.size();
    std::string().swap(bytes);  // give the memory back before building the message
    return problem(util::StatusCode::kResourceExhausted,
                   "out of memory reading the file (after " + std::to_string(read) + " bytes)");
  }
  if (std::ferror(file.get()) != 0) return problem(util::StatusCode::kIoError, "cannot read: " + OsReason(errno));
  return bytes;
}

util::Result<std::vector<std::uint8_t>> ReadFileBytesUpTo(const std::filesystem::path& path, std::uint64_t max_bytes,
                                                          std::string_view limit) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > max_bytes) {
    return util::InvalidArgument(path.string() + ": " + std::to_string(size) + " bytes, over " + std::string(limit));
  }
  auto bytes = ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status();
  std::vector<std::uint8_t> data(bytes->begin(), bytes->end());
  std::string().swap(*bytes);
  return data;
}

util::Status WriteFileBytes(const std::filesystem::path& path, std::string_view bytes) {
  return util::WriteFileAtomically(path, bytes);
}

std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t begin = 0;
  while (begin < text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(begin, end - begin);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    begin = end + 1;
  }
  return lines;
}

std::vector<std::string_view> SplitWhitespace(std::string_view text) {
  std::vector<std::string_view> fields;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i;
    const std::size_t begin = i;
    while (i < text.size() && text[i] != ' ' && text[i] != '\t') ++i;
    if (i > begin) fields.push_back(text.substr(begin, i - begin));
  }
  return fields;
}

std::string FormatDouble(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string FormatFloat(float value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string FormatScaledDouble(double value, int exponent10) {
  if (!std::isfinite(value) || value == 0) return FormatDouble(value);
  // Shortest scientific text "-d.ddde±XX": digits and a decimal exponent, then the shift.
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::scientific);
  const std::string_view text(buffer, static_cast<std::size_t>(result.ptr - buffer));
  const std::size_t e = text.find('e');
  std::string digits;
  for (char c : text.substr(0, e)) {
    if (c >= '0' && c <= '9') digits += c;
  }
  int exponent = 0;
  std::from_chars(text.data() + e + 1 + (text[e + 1] == '+' ? 1 : 0), text.data() + text.size(), exponent);
  exponent += exponent10;  // value = 0.d1d2... · 10^(exponent + 1)
  const std::string sign = value < 0 ? "-" : "";
  const int num_digits = static_cast<int>(digits.size());
  if (exponent >= 0 && exponent < 21) {
    if (num_digits <= exponent + 1) return sign + digits + std::string(exponent + 1 - num_digits, '0');
    return sign + digits.substr(0, exponent + 1) + "." + digits.substr(exponent + 1);
  }
  if (exponent < 0 && exponent >= -6) return sign + "0." + std::string(-exponent - 1, '0') + digits;
  std::string mantissa = digits.substr(0, 1);
  if (num_digits > 1) mantissa += "." + digits.substr(1);
  return sign + mantissa + "e" + std::to_string(exponent);
}

std::optional<double> ParseDouble(std::string_view text) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty() || text.front() == '+' || text.front() == ' ') return std::nullopt;
  double value = 0;
  const auto result = std::from_chars(text.data(), text.data() + text.size(), value);
  // from_chars reports out-of-range (1e999) with result_out_of_range: such a number is refused.
  if (result.ec != std::errc() || result.ptr != text.data() + text.size()) return std::nullopt;
  return value;
}

std::optional<double> ParseScaledDouble(std::string_view text, int exponent10) {
  const std::optional<double> plain = ParseDouble(text);
  if (!plain || !std::isfinite(*plain) || *plain == 0 || exponent10 == 0) return plain;
  std::string_view mantissa = text;
  long long exponent = 0;
  const std::size_t e = text.find_first_of("eE");
  if (e != std::string_view::npos) {
    mantissa = text.substr(0, e);
    std::string_view exponent_text = text.substr(e + 1);
    if (!exponent_text.empty() && exponent_text.front() == '+') exponent_text.remove_prefix(1);
    const auto result = std::from_chars(exponent_text.data(), exponent_text.data() + exponent_text.size(), exponent);
    if (result.ec != std::errc()) return std::nullopt;
  }
  return ParseDouble(std::string(mantissa) + "e" + std::to_string(exponent + exponent10));
}

std::optional<std::int64_t> ParseInt(std::string_view text) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty() || text.front() == '+') return std::nullopt;
  std::int64_t value = 0;
  const auto result = std::from_chars(text.data(), text.data() + text.size(), value);
  if (result.ec != std::errc() || result.ptr != text.data() + text.size()) return std::nullopt;
  return value;
}

}  // namespace posevote::io::internal
