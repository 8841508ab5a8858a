// Diagnostics: a collected list of user-facing errors and warnings about input files.
//
// Every message is printed as   FILE:LINE:COL: error: dotted.path: message
// so that editors and people can jump to it. Parsers and validators append to one
// Diagnostics object and keep going, so that all errors of a file are reported together.
// Not thread-safe: one Diagnostics per validation.
#pragma once

#include <cstddef>
#include <iosfwd>
#include <string>
#include <vector>

namespace posevote::util {

// A position in a source file. line and column are 1-based; 0 means unknown.
struct SourceMark {
  std::string file;
  int line = 0;
  int column = 0;
  // "file:line:col", "file:line", or "file"; "<unknown>" when the file is empty.
  std::string ToString() const;
};

enum class Severity { kError, kWarning, kNote };

struct Diagnostic {
  Severity severity = Severity::kError;
  SourceMark mark;
  std::string path;     // dotted config path ("voter.params.bandwidth_m"), may be empty
  std::string message;
  std::string ToString() const;  // "FILE:LINE:COL: error: path: message"
};

class Diagnostics {
 public:
  void Error(const SourceMark& mark, const std::string& path, const std::string& message);
  void Warning(const SourceMark& mark, const std::string& path, const std::string& message);
  void Note(const SourceMark& mark, const std::string& path, const std::string& message);
  void Append(const Diagnostics& other);

  bool has_errors() const { return num_errors_ > 0; }
  std::size_t num_errors() const { return num_errors_; }
  const std::vector<Diagnostic>& entries() const { return entries_; }
  bool empty() const { return entries_.empty(); }

  // One diagnostic per line.
  std::string ToString() const;
  void Print(std::ostream& os) const;

 private:
  std::vector<Diagnostic> entries_;
  std::size_t num_errors_ = 0;
};

}  // namespace posevote::util
