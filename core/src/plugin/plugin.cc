#include "posevote/plugin/plugin.h"

#include <algorithm>

#include "posevote/util/strings.h"

namespace posevote::plugin {
// Out of line so that Plugin's vtable and typeinfo live in libposevote_core alone, which
// makes dynamic_cast work across plugin libraries opened with RTLD_LOCAL.
Plugin::~Plugin() = default;

namespace {

std::vector<std::string> CapabilityWords(std::initializer_list<std::string_view> words) {
  std::vector<std::string> out;
  for (const std::string_view w : words) out.emplace_back(w);
  return out;
}

// Every scalar at the dotted `path` below `node`; a list on the way fans out to its elements.
void ScalarsAtPath(const config::ConfigNode& node, const std::vector<std::string>& path, std::size_t depth,
               std::vector<const config::ConfigNode*>& out) {
  if (node.is_sequence()) {
    for (const config::ConfigNode& item : node.items()) ScalarsAtPath(item, path, depth, out);
    return;
  }
  if (depth == path.size()) {
    if (node.is_scalar()) out.push_back(&node);
    return;
  }
  if (!node.is_map()) return;
  if (const config::ConfigNode* child = node.Find(path[depth])) ScalarsAtPath(*child, path, depth + 1, out);
}

bool SameScalarValue(const config::ConfigNode& scalar, const std::string& value) {
  const std::optional<bool> a = scalar.AsBool();
  const std::optional<bool> b = config::ConfigNode::Scalar(value).AsBool();
  if (a && b) return *a == *b;
  return scalar.scalar() == value;
}

void AddNewWords(std::vector<std::string>& to, const std::vector<std::string>& words) {
  for (const std::string& w : words) {
    if (std::find(to.begin(), to.end(), w) == to.end()) to.push_back(w);
  }
}

}  // namespace

Capabilities Capabilities::Of(std::initializer_list<std::string_view> requires_words,
                              std::initializer_list<std::string_view> provides_words) {
  Capabilities c;
  c.declared = true;
  c.requires_ = CapabilityWords(requires_words);
  c.provides = CapabilityWords(provides_words);
  return c;
}

Capabilities& Capabilities::ProvidesIf(std::string param, std::string value, std::initializer_list<std::string_view> words) {
  rules.push_back({std::move(param), std::move(value), false, CapabilityWords(words), {}});
  return *this;
}

Capabilities& Capabilities::ProvidesUnless(std::string param, std::string value,
                                           std::initializer_list<std::string_view> words) {
  rules.push_back({std::move(param), std::move(value), true, CapabilityWords(words), {}});
  return *this;
}

Capabilities& Capabilities::RequiresIf(std::string param, std::string value, std::initializer_list<std::string_view> words) {
  rules.push_back({std::move(param), std::move(value), false, {}, CapabilityWords(words)});
  return *this;
}

bool Capabilities::Applies(const CapabilityRule& rule, const config::ConfigNode& resolved_params) {
  std::vector<const config::ConfigNode*> scalars;
  ScalarsAtPath(resolved_params, util::Split(rule.param, '.'), 0, scalars);
  const bool found = std::any_of(scalars.begin(), scalars.end(),
                                 [&](const config::ConfigNode* s) { return SameScalarValue(*s, rule.value); });
  return found != rule.negate;
}

// The fixed words (member `fixed`), then those of each applying rule (member `added`).
std::vector<std::string> Capabilities::WordsFor(const config::ConfigNode& resolved_params,
                                                std::vector<std::string> Capabilities::*fixed,
                                                std::vector<std::string> CapabilityRule::*added) const {
  std::vector<std::string> out;
  AddNewWords(out, this->*fixed);
  for (const CapabilityRule& rule : rules) {
    if (Applies(rule, resolved_params)) AddNewWords(out, rule.*added);
  }
  return out;
}

std::vector<std::string> Capabilities::ProvidesFor(const config::ConfigNode& resolved_params) const {
  return WordsFor(resolved_params, &Capabilities::provides, &CapabilityRule::provides);
}

std::vector<std::string> Capabilities::RequiresFor(const config::ConfigNode& resolved_params) const {
  return WordsFor(resolved_params, &Capabilities::requires_, &CapabilityRule::requires_);
}
}  // namespace posevote::plugin
