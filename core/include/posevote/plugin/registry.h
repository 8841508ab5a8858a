// Registry: plugin factories keyed "kind/name".
//
// Each entry carries a one-line description, the parameter schema, and a factory that builds
// a configured instance from validated params. A Registry is filled by register functions
// (built in, or found in shared libraries by plugin::Loader) and is read-only afterwards:
// concurrent Find/Create calls on a registry nobody is adding to are safe.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/config/schema.h"
#include "posevote/plugin/plugin.h"
#include "posevote/util/status.h"

namespace posevote::plugin {

using Factory = std::function<util::Result<std::unique_ptr<Plugin>>(const config::ConfigNode& resolved_params)>;

struct PluginInfo {
  std::string key;          // "voter/wvwv": kind, slash, name
  std::string description;  // one line
  std::shared_ptr<const config::ParamSchema> schema;  // never null
  Factory factory;
  std::string library;      // path of the .so it came from, or "<builtin>"
  // A stage's capabilities (plugin.h), checked between stages without creating them; evaluated
  // on schema->WithDefaults(params), so that params a caller did not resolve (an empty map for
  // "all defaults") give the instance's capabilities.
  Capabilities capabilities;

  std::string kind() const;  // the part before the slash
  std::string name() const;  // the part after the slash
};

// Builds a PluginInfo for `Impl`, made from validated params by its
//   static util::Result<std::unique_ptr<Impl>> Create(const Options&)
// (the pattern of every plugin with options: a private constructor behind Create, which checks
// the options with the plugin's schema), or as Impl(options) for a plugin without one (options
// the schema cannot refuse).
template <typename Impl, typename Options>
PluginInfo MakePluginInfo(std::string key, std::string description, config::OptionsSchema<Options> schema,
                          Capabilities capabilities = {}) {
  PluginInfo info;
  info.key = std::move(key);
  info.description = std::move(description);
  info.schema = schema.shared_schema();
  info.capabilities = std::move(capabilities);
  info.factory = [schema](const config::ConfigNode& params) -> util::Result<std::unique_ptr<Plugin>> {
    const Options options = schema.Read(params);
    if constexpr (requires { Impl::Create(options); }) {
      auto created = Impl::Create(options);
      if (!created.ok()) return created.status();
      return std::unique_ptr<Plugin>(std::move(created).value());
    } else {
      return std::unique_ptr<Plugin>(std::make_unique<Impl>(options));
    }
  };
  return info;
}

class Registry : public config::ComponentResolver {
 public:
  Registry() = default;
  Registry(const Registry&) = delete;
  Registry& operator=(const Registry&) = delete;
  Registry(Registry&&) = default;
  Registry& operator=(Registry&&) = default;

  // Adds one plugin. Errors: kInvalidArgument for a malformed key ("kind/name", lowercase
  // letters, digits, '_' only) or a missing factory/schema; kAlreadyExists for a duplicate key
  // (the message names both libraries).
  util::Status Add(PluginInfo info);
  // Moves every entry of `other` into this registry. On a duplicate nothing is moved and the
  // Status names the key and both libraries.
  util::Status Merge(Registry&& other);
  // Sets PluginInfo::library of every entry. The loader stamps the staging registry that a
  // library's register function filled with that library's path before merging it.
  void SetLibrary(const std::string& library);

  const PluginInfo* Find(std::string_view key) const;
  // All entries of a kind ("" = all), sorted by key.
  std::vector<const PluginInfo*> List(std::string_view kind = "") const;
  std::vector<std::string> Keys(std::string_view kind = "") const;
  std::size_t size() const { return entries_.size(); }

  // kNotFound Status for an unknown key: lists the known keys of that kind and the closest match.
  util::Status UnknownKey(std::string_view key) const;

  // Creates an instance from params: they are resolved by the plugin's schema first (a resolved
  // map stays as it is; a partial one gets its defaults), and params the schema refuses (a range,
  // a choice, a cross-field rule) are refused with kInvalidArgument listing the schema's
  // diagnostics, "FILE:LINE:COL: error: PATH.param: message" as Resolve writes them for a file.
  // `path` is the dotted config path of the params ("" = the key, "voter/wvwv").
  util::Result<std::unique_ptr<Plugin>> CreatePlugin(std::string_view key, const config::ConfigNode& params,
                                                     const std::string& path = "") const;

  // Typed creation: checks that `key` is of Interface::kKind.
  template <typename Interface>
  util::Result<std::unique_ptr<Interface>> Create(std::string_view key, const config::ConfigNode& resolved_params,
                                                  const std::string& path = "") const {
    if (!key.starts_with(std::string(Interface::kKind) + "/")) {
      return util::InvalidArgument("plugin '" + std::string(key) + "' is not of kind '" +
                                   std::string(Interface::kKind) + "'");
    }
    auto created = CreatePlugin(key, resolved_params, path);
    if (!created.ok()) return created.status();
    std::unique_ptr<Plugin> base = std::move(created).value();
    auto* typed = dynamic_cast<Interface*>(base.get());
    if (typed == nullptr) {
      return util::Internal("plugin '" + std::string(key) + "' does not implement the " +
                            std::string(Interface::kKind) + " interface");
    }
    base.release();
    return std::unique_ptr<Interface>(typed);
  }

  // config::ComponentResolver
  const config::ParamSchema* FindSchema(const std::string& kind, const std::string& key,
                                        const util::SourceMark& mark, const std::string& path,
                                        util::Diagnostics& diagnostics) const override;

 private:
  std::vector<PluginInfo> entries_;  // sorted by key
};

}  // namespace posevote::plugin
