// Private to core/config: what the YAML parser (yaml_parse.cc) shares with the `--set`
// overrides (overrides.cc) and the emitter (yaml_emit.cc).
#pragma once

#include <yaml-cpp/mark.h>

#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "posevote/config/node.h"
#include "posevote/util/diagnostics.h"

namespace posevote::config::internal {

// Source name of the marks of nodes that come from `--set` overrides.
inline constexpr const char* kOverrideSource = "--set";

// Maps a yaml-cpp mark (0-based) to a SourceMark (1-based) of the text being parsed.
using MarkMapper = std::function<util::SourceMark(const YAML::Mark&)>;

// The words a plain scalar reads as null: empty, ~, null, Null, NULL.
bool IsNullWord(std::string_view text);

// Parses one YAML document. Returns nullopt when errors were reported (under `root_path`), and a
// Null node when the text holds no document at all.
std::optional<ConfigNode> ParseDocument(std::string_view text, const MarkMapper& to_mark, const std::string& root_path,
                                        util::Diagnostics& diagnostics);

}  // namespace posevote::config::internal
