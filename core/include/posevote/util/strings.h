// Small string helpers shared by config, plugin and CLI code.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace posevote::util {

// Levenshtein edit distance (insert, delete, substitute each cost 1).
std::size_t EditDistance(std::string_view a, std::string_view b);

// The candidate closest to `name` by edit distance, if it is close enough to be a plausible
// typo (distance <= max(2, |name| / 3)); ties go to the first candidate.
std::optional<std::string> ClosestMatch(std::string_view name, const std::vector<std::string>& candidates);

// " (did you mean 'x'?)" or "" when no candidate is close.
std::string DidYouMean(std::string_view name, const std::vector<std::string>& candidates);

// Joins with a separator: Join({"a","b"}, ", ") == "a, b".
std::string Join(const std::vector<std::string>& parts, std::string_view separator);

// Splits on a single character; keeps empty parts.
std::vector<std::string> Split(std::string_view text, char separator);

bool StartsWith(std::string_view text, std::string_view prefix);
bool EndsWith(std::string_view text, std::string_view suffix);

// An environment variable used as a switch: on when it is set, non-empty and not "0".
bool EnvironmentSwitch(const char* name);

}  // namespace posevote::util
