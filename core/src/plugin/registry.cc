#include "posevote/plugin/registry.h"

#include <algorithm>
#include <cctype>

#include "posevote/util/strings.h"

namespace posevote::plugin {

namespace {
bool IsValidKeyPart(std::string_view part) {
  if (part.empty()) return false;
  return std::all_of(part.begin(), part.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
  });
}
std::string_view KindOf(std::string_view key) {
  const auto slash = key.find('/');
  return slash == std::string_view::npos ? std::string_view() : key.substr(0, slash);
}
}  // namespace

std::string PluginInfo::kind() const { return std::string(KindOf(key)); }
std::string PluginInfo::name() const {
  const auto slash = key.find('/');
  return slash == std::string::npos ? key : key.substr(slash + 1);
}

util::Status Registry::Add(PluginInfo info) {
  const auto slash = info.key.find('/');
  if (slash == std::string::npos || !IsValidKeyPart(std::string_view(info.key).substr(0, slash)) ||
      !IsValidKeyPart(std::string_view(info.key).substr(slash + 1))) {
    return util::InvalidArgument("plugin key '" + info.key +
                                 "' is malformed: expected kind/name of lowercase letters, digits and '_'");
  }
  if (!info.factory) return util::InvalidArgument("plugin '" + info.key + "' has no factory");
  if (!info.schema) return util::InvalidArgument("plugin '" + info.key + "' has no parameter schema");
  if (info.library.empty()) info.library = "<builtin>";
  auto it = std::lower_bound(entries_.begin(), entries_.end(), info.key,
                             [](const PluginInfo& e, const std::string& key) { return e.key < key; });
  if (it != entries_.end() && it->key == info.key) {
    return {util::StatusCode::kAlreadyExists, "plugin '" + info.key + "' from " + info.library +
                                                  " is already registered by " + it->library};
  }
  entries_.insert(it, std::move(info));
  return util::Status::Ok();
}

util::Status Registry::Merge(Registry&& other) {
  for (const PluginInfo& info : other.entries_) {
    if (const PluginInfo* existing = Find(info.key)) {
      return {util::StatusCode::kAlreadyExists, "plugin '" + info.key + "' from " + info.library +
                                                    " is already registered by " + existing->library};
    }
  }
  for (PluginInfo& info : other.entries_) PV_CHECK(Add(std::move(info)).ok());
  other.entries_.clear();
  return util::Status::Ok();
}

void Registry::SetLibrary(const std::string& library) {
  for (PluginInfo& info : entries_) info.library = library;
}

const PluginInfo* Registry::Find(std::string_view key) const {
  auto it = std::lower_bound(entries_.begin(), entries_.end(), key,
                             [](const PluginInfo& e, std::string_view k) { return e.key < k; });
  return (it != entries_.end() && it->key == key) ? &*it : nullptr;
}

std::vector<const PluginInfo*> Registry::List(std::string_view kind) const {
  std::vector<const PluginInfo*> out;
  for (const PluginInfo& e : entries_) {
    if (kind.empty() || KindOf(e.key) == kind) out.push_back(&e);
  }
  return out;
}

std::vector<std::string> Registry::Keys(std::string_view kind) const {
  std::vector<std::string> keys;
  for (const PluginInfo* e : List(kind)) keys.push_back(e->key);
  return keys;
}

util::Status Registry::UnknownKey(std::string_view key) const {
  const std::string_view kind = KindOf(key);
  std::vector<std::string> known = Keys(kind);
  std::string message = "unknown plugin '" + std::string(key) + "'";
  if (kind.empty()) {
    message += ": expected kind/name";
    known = Keys();
  }
  message += util::DidYouMean(key, known);
  if (known.empty()) {
    message += "; no plugins of kind '" + std::string(kind) + "' are loaded";
  } else {
    message += "; known" + (kind.empty() ? std::string() : " " + std::string(kind)) + " plugins: " +
               util::Join(known, ", ");
  }
  return util::NotFound(message);
}

util::Result<std::unique_ptr<Plugin>> Registry::CreatePlugin(std::string_view key, const config::ConfigNode& params,
                                                             const std::string& path) const {
  const PluginInfo* info = Find(key);
  if (info == nullptr) return UnknownKey(key);
  util::Diagnostics diagnostics;
  const config::ConfigNode resolved = info->schema->Resolve(params, path.empty() ? info->key : path, this, diagnostics);
  if (diagnostics.has_errors()) {
    return util::InvalidArgument("creating '" + info->key + "': " + config::ErrorsToStatus(diagnostics).message());
  }
  auto created = info->factory(resolved);
  if (!created.ok()) {
    return util::Status(created.status().code(), "creating '" + info->key + "': " + created.status().message());
  }
  std::unique_ptr<Plugin> plugin = std::move(created).value();
  if (plugin == nullptr) return util::Internal("factory of '" + info->key + "' returned null");
  plugin->key_ = info->key;
  plugin->declared_provides_ = info->capabilities.ProvidesFor(resolved);
  plugin->declared_requires_ = info->capabilities.RequiresFor(resolved);
  return plugin;
}

const config::ParamSchema* Registry::FindSchema(const std::string& kind, const std::string& key,
                                                const util::SourceMark& mark, const std::string& path,
                                                util::Diagnostics& diagnostics) const {
  if (KindOf(key) != kind) {
    std::vector<std::string> known = Keys(kind);
    diagnostics.Error(mark, path,
                      "'" + key + "' is not a " + kind + " plugin" +
                          util::DidYouMean(kind + "/" + key, known) +
                          (known.empty() ? "" : "; known " + kind + " plugins: " + util::Join(known, ", ")));
    return nullptr;
  }
  const PluginInfo* info = Find(key);
  if (info == nullptr) {
    diagnostics.Error(mark, path, UnknownKey(key).message());
    return nullptr;
  }
  return info->schema.get();
}

}  // namespace posevote::plugin
