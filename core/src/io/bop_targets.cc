// BOP target lists (test_targets_bop19.json and the like): which objects of which images a
// method is scored on (io/bop.h).
#include "posevote/io/bop.h"

#include <nlohmann/json.hpp>

#include "bop_internal.h"
#include "json_file.h"

namespace posevote::io {

using bop_internal::ParseTargets;
using bop_internal::ParseTargetsJson;

namespace bop_internal {

// Every problem of a targets file's JSON; the targets that parsed.
std::vector<BopTarget> ParseTargetsJson(Checked<json> root, const std::string& file,
                                        std::vector<FileProblem>& problems) {
  std::vector<BopTarget> targets;
  if (!root.ok()) {
    problems.push_back(root.problem());
    return targets;
  }
  const JsonChecker check(file, problems);
  const KeyPath top;
  if (!check.IsArray(*root, top)) return targets;
  for (std::size_t i = 0; i < root->size(); ++i) {
    const json& entry = (*root)[i];
    const KeyPath key = top.Index(i);
    const std::size_t before = problems.size();
    BopTarget target;
    check.IntMember(entry, key, "scene_id", target.scene_id);
    check.IntMember(entry, key, "im_id", target.im_id);
    if (entry.is_object() && (entry.contains("obj_id") || entry.contains("inst_count"))) {
      check.IntMember(entry, key, "obj_id", target.obj_id);
      check.IntMember(entry, key, "inst_count", target.inst_count);
    }
    if (problems.size() == before) targets.push_back(target);
  }
  return targets;
}

std::vector<BopTarget> ParseTargets(const fs::path& path, std::vector<FileProblem>& problems) {
  return ParseTargetsJson(internal::LoadJsonFile(path), path.string(), problems);
}

}  // namespace bop_internal

util::Result<std::vector<BopTarget>> ReadBopTargets(const fs::path& path) {
  const auto read = [&]() -> util::Result<std::vector<BopTarget>> {
    std::vector<FileProblem> problems;
    std::vector<BopTarget> targets = ParseTargets(path, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return targets;
  };
  return internal::CatchOutOfMemory(path.string(), "reading the targets", read);
}

util::Result<std::vector<BopTarget>> ParseBopTargets(std::string_view text, const std::string& file) {
  const auto read = [&]() -> util::Result<std::vector<BopTarget>> {
    std::vector<FileProblem> problems;
    std::vector<BopTarget> targets = ParseTargetsJson(internal::ParseJsonText(text, file), file, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return targets;
  };
  return internal::CatchOutOfMemory(file, "reading the targets", read);
}

}  // namespace posevote::io
