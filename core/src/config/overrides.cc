// `--set KEY=VALUE` command-line overrides of a config tree.
#include <string>
#include <string_view>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/util/strings.h"
#include "yaml_internal.h"

namespace posevote::config {

namespace {

using internal::kOverrideSource;
using internal::MarkMapper;

// `--set voter.type=voter/meanshift` on {type: voter/wvwv, params: {top_k: 80}}: the params written
// in the file were meant for the old type, so they are dropped (with a note); params set by
// `--set` overrides stay.
void DropParamsOfReplacedType(ConfigNode& component, const ConfigNode& new_type, const std::string& path,
                              const util::SourceMark& mark, util::Diagnostics& diagnostics) {
  const ConfigNode* old_type = component.Find("type");
  ConfigNode* params = component.FindMutable("params");
  if (old_type == nullptr || !old_type->is_scalar() || !new_type.is_scalar() ||
      old_type->scalar() == new_type.scalar() || params == nullptr || !params->is_map()) {
    return;
  }
  std::vector<std::string> dropped;
  std::erase_if(params->mutable_entries(), [&](const ConfigEntry& entry) {
    if (entry.key_mark.file == kOverrideSource) return false;
    dropped.push_back(entry.key);
    return true;
  });
  if (dropped.empty()) return;
  diagnostics.Note(mark, ChildPath(path, "params"),
                   "dropped " + util::Join(dropped, ", ") + " (written for '" + old_type->scalar() +
                       "'): the type is now '" + new_type.scalar() + "'");
}


}  // namespace

bool ApplyOverride(ConfigNode& root, std::string_view assignment, int index, util::Diagnostics& diagnostics) {
  const auto at = [index](std::size_t offset) {
    return util::SourceMark{kOverrideSource, index, static_cast<int>(offset) + 1};
  };
  const std::string quoted_assignment = "'" + std::string(assignment) + "'";
  const std::size_t equals = assignment.find('=');
  if (equals == std::string_view::npos) {
    diagnostics.Error(at(0), "",
                      "malformed override " + quoted_assignment + ": expected key=value, e.g. voter.params.top_k=40");
    return false;
  }
  const std::string key(assignment.substr(0, equals));
  if (key.empty()) {
    diagnostics.Error(at(0), "", "malformed override " + quoted_assignment + ": the key before '=' is empty");
    return false;
  }
  const std::vector<std::string> segments = util::Split(key, '.');
  std::vector<std::size_t> offsets;
  for (std::size_t i = 0, offset = 0; i < segments.size(); offset += segments[i].size() + 1, ++i) {
    if (segments[i].empty()) {
      diagnostics.Error(at(offset), "",
                        "malformed override " + quoted_assignment + ": empty path segment in '" + key + "'");
      return false;
    }
    offsets.push_back(offset);
  }

  const std::size_t value_offset = equals + 1;
  const MarkMapper to_mark = [index, value_offset](const YAML::Mark& mark) {
    if (mark.is_null() || mark.line < 0 || mark.column < 0) return util::SourceMark{kOverrideSource, index, 0};
    const int column = mark.column + (mark.line == 0 ? static_cast<int>(value_offset) : 0);
    return util::SourceMark{kOverrideSource, index, column + 1};
  };
  std::optional<ConfigNode> value = internal::ParseDocument(assignment.substr(value_offset), to_mark, key, diagnostics);
  if (!value) return false;
  if (value->is_null() && value->mark().file.empty()) value->set_mark(at(value_offset));

  if (!root.is_null() && !root.is_map()) {
    diagnostics.Error(
        at(0), key,
        "cannot apply override: the config is a " + std::string(ConfigNode::TypeName(root.type())) + ", not a map");
    return false;
  }
  // Edits a copy, so that a failed override leaves `root` as it was.
  ConfigNode updated = root.is_null() ? ConfigNode::Map(root.mark()) : root;
  ConfigNode* node = &updated;
  std::string walked;
  for (std::size_t i = 0; i + 1 < segments.size(); ++i) {
    walked = ChildPath(walked, segments[i]);
    ConfigNode* child = node->FindMutable(segments[i]);
    if (child == nullptr) {
      node->Set(segments[i], ConfigNode::Map(at(offsets[i])), at(offsets[i]));
      child = node->FindMutable(segments[i]);
    } else if (child->is_null()) {
      *child = ConfigNode::Map(at(offsets[i]));
    } else if (child->is_scalar() && child->scalar().find('/') != std::string::npos &&
               (segments[i + 1] == "type" || segments[i + 1] == "params")) {
      // A component written as a bare name (`voter: voter/wvwv`) takes `voter.params.x=...` too.
      ConfigNode component = ConfigNode::Map(child->mark());
      component.Set("type", *child, child->mark());
      *child = std::move(component);
    } else if (!child->is_map()) {
      diagnostics.Error(at(offsets[i]), walked,
                        "cannot set '" + key + "': '" + walked + "' is a " +
                            std::string(ConfigNode::TypeName(child->type())) + " (at " + child->mark().ToString() +
                            "), not a map");
      return false;
    }
    node = child;
  }
  const std::size_t last = segments.size() - 1;
  if (segments[last] == "type") DropParamsOfReplacedType(*node, *value, walked, at(offsets[last]), diagnostics);
  node->Set(segments[last], std::move(*value), at(offsets[last]));
  root = std::move(updated);
  return true;
}

}  // namespace posevote::config
