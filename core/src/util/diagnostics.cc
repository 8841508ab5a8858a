#include "posevote/util/diagnostics.h"

#include <ostream>

namespace posevote::util {

std::string SourceMark::ToString() const {
  if (file.empty()) return "<unknown>";
  std::string s = file;
  if (line > 0) {
    s += ":" + std::to_string(line);
    if (column > 0) s += ":" + std::to_string(column);
  }
  return s;
}

std::string Diagnostic::ToString() const {
  const char* label = severity == Severity::kError ? "error" : severity == Severity::kWarning ? "warning" : "note";
  std::string s = mark.ToString() + ": " + label + ": ";
  if (!path.empty()) s += path + ": ";
  return s + message;
}

void Diagnostics::Error(const SourceMark& mark, const std::string& path, const std::string& message) {
  entries_.push_back({Severity::kError, mark, path, message});
  ++num_errors_;
}
void Diagnostics::Warning(const SourceMark& mark, const std::string& path, const std::string& message) {
  entries_.push_back({Severity::kWarning, mark, path, message});
}
void Diagnostics::Note(const SourceMark& mark, const std::string& path, const std::string& message) {
  entries_.push_back({Severity::kNote, mark, path, message});
}
void Diagnostics::Append(const Diagnostics& other) {
  entries_.insert(entries_.end(), other.entries_.begin(), other.entries_.end());
  num_errors_ += other.num_errors_;
}

std::string Diagnostics::ToString() const {
  std::string s;
  for (const Diagnostic& d : entries_) s += d.ToString() + "\n";
  return s;
}
void Diagnostics::Print(std::ostream& os) const { os << ToString(); }

}  // namespace posevote::util
