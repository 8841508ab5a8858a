#include "posevote/plugin/loader.h"

#include <dlfcn.h>
#include <link.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "posevote/plugin/abi.h"
#include "posevote/plugin/manifest.h"
#include "posevote/util/sha256.h"
#include "posevote/util/strings.h"

namespace posevote::plugin {

namespace fs = std::filesystem;

namespace {

constexpr char kAbiSymbol[] = "posevote_plugin_abi";
constexpr char kRegisterSymbol[] = "posevote_plugin_register";
constexpr std::string_view kFilePrefix = "libposevote_";
constexpr std::string_view kFileSuffix = ".so";
// Room for the register function's message; longer messages are cut.
constexpr std::size_t kErrorBufferSize = 4096;

util::Status LibraryError(util::StatusCode code, const std::string& path, const std::string& cause) {
  return {code, "plugin library '" + path + "': " + cause};
}

std::string LastDlError() {
  const char* error = dlerror();
  return error != nullptr ? error : "unknown dynamic loader error";
}

// dlsym on a handle also searches the library's dependencies; only a symbol that the library
// itself defines counts (a dependency that happens to export the name must not stand in).
void* OwnSymbol(void* handle, const char* name) {
  void* symbol = dlsym(handle, name);
  if (symbol == nullptr) return nullptr;
  link_map* library = nullptr;
  Dl_info owner{};
  if (dlinfo(handle, RTLD_DI_LINKMAP, &library) != 0 || library == nullptr || dladdr(symbol, &owner) == 0 ||
      owner.dli_fname == nullptr || library->l_name == nullptr) {
    return symbol;  // cannot tell the owner: trust dlsym
  }
  return std::strcmp(owner.dli_fname, library->l_name) == 0 ? symbol : nullptr;
}

bool IsPluginFileName(std::string_view name) {
  return name.size() > kFilePrefix.size() + kFileSuffix.size() && name.starts_with(kFilePrefix) &&
         name.ends_with(kFileSuffix);
}

// "a/./b/" → "a/b"; the root stays "/".
std::string NormalizeFolder(const std::string& folder) {
  std::string normal = fs::path(folder).lexically_normal().string();
  while (normal.size() > 1 && normal.back() == '/') normal.pop_back();
  return normal;
}

constexpr const char* kAllowUntrustedVariable = "POSEVOTE_ALLOW_UNTRUSTED_PLUGINS";

std::string OctalMode(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof(text), "%04o", static_cast<unsigned>(mode & 07777));
  return text;
}

}  // namespace

bool UntrustedPluginsAllowedByEnvironment() {
  const char* value = std::getenv(kAllowUntrustedVariable);
  return value != nullptr && std::string_view(value) == "1";
}

util::Status CheckPluginPathTrusted(const std::string& path, bool is_folder) {
  const bool is_manifest = std::string_view(path).ends_with(".manifest.yaml");
  const std::string what =
      std::string(is_folder ? "plugin folder '" : is_manifest ? "plugin manifest '" : "plugin library '") + path + "': ";
  const std::string remedy = std::string("; set ") + kAllowUntrustedVariable + "=1 to load it anyway";
  if (!fs::path(path).is_absolute()) {
    return util::FailedPrecondition(what + "not trusted: not an absolute path (a relative entry would resolve " +
                                    "against the current directory); write it as an absolute path" + remedy);
  }
  struct stat info {};
  if (stat(path.c_str(), &info) != 0) {
    return util::IoError(what + "cannot be examined: " + std::error_code(errno, std::generic_category()).message());
  }
  const uid_t user = getuid();
  if (info.st_uid != 0 && info.st_uid != user) {
    return util::FailedPrecondition(what + "not trusted: owned by uid " + std::to_string(info.st_uid) +
                                    ", not by root or the invoking user (uid " + std::to_string(user) +
                                    "), so its owner could change what is loaded" + remedy);
  }
  for (const auto& [bit, who] : {std::pair{S_IWGRP, "group"}, std::pair{S_IWOTH, "others"}}) {
    if ((info.st_mode & bit) != 0) {
      return util::FailedPrecondition(what + "not trusted: writable by " + who + " (mode " + OctalMode(info.st_mode) +
                                      "); make it writable by its owner only (chmod go-w)" + remedy);
    }
  }
  return util::Status::Ok();
}

namespace {

// Opens `real_path` (after the caller resolved it) and runs its register function into
// `staging`; `family` gets the ABI record's family. Messages name `path` as the caller gave it.
util::Status OpenLibrary(const std::string& path, const std::string& real_path, Registry& staging,
                         std::string& family) {
  // Opened by its real path so that a bare file name is never looked up on the library path.
  // The handle is deliberately never closed (see the header).
  void* handle = dlopen(real_path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    return LibraryError(util::StatusCode::kParseError, path, "not a loadable shared library: " + LastDlError());
  }
  void* abi_symbol = OwnSymbol(handle, kAbiSymbol);
  void* register_symbol = OwnSymbol(handle, kRegisterSymbol);
  if (abi_symbol == nullptr || register_symbol == nullptr) {
    std::vector<std::string> missing;
    if (abi_symbol == nullptr) missing.emplace_back(kAbiSymbol);
    if (register_symbol == nullptr) missing.emplace_back(kRegisterSymbol);
    return LibraryError(util::StatusCode::kNotFound, path,
                        "not a posevote plugin library: it does not export " + util::Join(missing, " and ") +
                            " (define both with POSEVOTE_PLUGIN_LIBRARY)");
  }

  const auto* abi = static_cast<const PosevotePluginAbi*>(abi_symbol);
  const std::string mismatch = AbiMismatch(*abi, HostAbi(abi->family));
  if (!mismatch.empty()) {
    return LibraryError(util::StatusCode::kAbiMismatch, path,
                        "ABI mismatch: " + mismatch + "; rebuild it against this posevote");
  }

  PosevoteRegisterFn register_function = nullptr;
  static_assert(sizeof(register_function) == sizeof(register_symbol));
  std::memcpy(&register_function, &register_symbol, sizeof(register_function));
  std::vector<char> message(kErrorBufferSize, '\0');
  int result = 0;
  // The entry point must not throw (it is a C function); a hand-written one might.
  try {
    result = register_function(&staging, message.data(), message.size());
  } catch (const std::exception& e) {
    return LibraryError(util::StatusCode::kInternal, path,
                        std::string("register function let an exception escape: ") + e.what());
  } catch (...) {
    return LibraryError(util::StatusCode::kInternal, path, "register function let an unknown exception escape");
  }
  message.back() = '\0';
  if (result != 0) {
    return LibraryError(util::StatusCode::kInternal, path,
                        "register function failed: " +
                            (message.front() != '\0' ? std::string(message.data()) : std::string("(no message)")));
  }
  family = abi->family != nullptr ? abi->family : "";
  staging.SetLibrary(path);
  return util::Status::Ok();
}

std::string EmittedSchema(const config::ParamSchema& schema) { return config::EmitYaml(SchemaToNode(schema)); }

// A library described by its manifest and opened on first use: the factory of each of its
// registry entries opens it (once, for all of them), checks it against the manifest and calls
// the library's own factory. Thread-safe: Open is serialised.
class LazyLibrary {
 public:
  LazyLibrary(std::string path, std::string real_path, std::string manifest_path, Manifest manifest, bool verify)
      : path_(std::move(path)),
        real_path_(std::move(real_path)),
        manifest_path_(std::move(manifest_path)),
        manifest_(std::move(manifest)),
        verify_(verify) {}

  util::Result<std::unique_ptr<Plugin>> Create(const std::string& key, const config::ConfigNode& params) {
    PV_RETURN_IF_ERROR(Open());
    const PluginInfo* info = opened_.Find(key);
    PV_CHECK(info != nullptr);  // Open checked that the library registers every key of the manifest
    // The manifest's schema resolved `params` (Registry::CreatePlugin), its rules through CheckRule;
    // the library's own schema resolves them again, so that an unverified library (untrusted
    // plugins allowed) is held to its own params. Components were resolved by the caller's
    // registry; each is checked by its own plugin when made.
    util::Diagnostics diagnostics;
    const config::ConfigNode resolved = info->schema->Resolve(params, key, &config::UncheckedComponents(), diagnostics);
    PV_RETURN_IF_ERROR(config::ErrorsToStatus(diagnostics));
    return info->factory(resolved);
  }

  // Runs rule `index` of the library's own schema of `key` (of the map at `nested`, a path of
  // param names below the plugin's params) on `resolved`: what a manifest's rule stands for, as
  // ParamRule::check. Opens the library on first use; a library that cannot be opened, or whose
  // rule is another than the manifest lists, is itself the error.
  std::string CheckRule(const std::string& key, const std::vector<std::string>& nested, std::size_t index,
                        const std::string& description, const config::ConfigNode& resolved) {
    const std::string unchecked = "the rule '" + description + "' of " + key + " could not be checked: ";
    if (const util::Status opened = Open(); !opened.ok()) return unchecked + opened.message();
    const config::ParamSchema* schema = opened_.Find(key)->schema.get();  // Open checked the keys
    for (const std::string& name : nested) {
      const config::ParamSpec* spec = schema->Find(name);
      schema = spec != nullptr ? spec->nested.get() : nullptr;
      if (schema == nullptr) return unchecked + "the library's params have no map '" + name + "'";
    }
    if (index >= schema->rules().size() || schema->rules()[index].description != description ||
        !schema->rules()[index].check) {
      return unchecked + "the library does not have it (its manifest is out of date; rebuild the library)";
    }
    return schema->rules()[index].check(resolved);
  }

 private:
  util::Status Open() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!tried_) {
      tried_ = true;
      status_ = OpenAndVerify();
    }
    return status_;
  }

  util::Status Mismatch(const std::string& what) const {
    return LibraryError(util::StatusCode::kFailedPrecondition, path_,
                        "does not match its manifest '" + manifest_path_ + "': " + what +
                            "; rebuild the library (its manifest is written with it) or set " +
                            kAllowUntrustedVariable + "=1 to load it anyway");
  }

  util::Status OpenAndVerify() {
    if (verify_) {
      // The library may have been replaced since it was described: check it again, then its hash.
      PV_RETURN_IF_ERROR(CheckPluginPathTrusted(path_, /*is_folder=*/false));
      util::Result<std::string> hash = util::Sha256OfFile(real_path_);
      if (!hash.ok()) return LibraryError(hash.status().code(), path_, hash.status().message());
      if (*hash != manifest_.sha256) {
        return Mismatch("the file's sha256 is " + *hash + ", the manifest says " + manifest_.sha256 +
                        " (the library was changed after its manifest was written)");
      }
    }
    std::string family;
    PV_RETURN_IF_ERROR(OpenLibrary(path_, real_path_, opened_, family));
    std::vector<std::string> listed;
    for (const ManifestPlugin& plugin : manifest_.plugins) listed.push_back(plugin.key);
    const std::vector<std::string> registered = opened_.Keys();
    if (registered != listed) {
      // Always refused: the registry entries (and their keys) came from the manifest.
      return Mismatch("it registers " + util::Join(registered, ", ") + "; the manifest lists " +
                      util::Join(listed, ", "));
    }
    if (verify_) {
      for (const ManifestPlugin& plugin : manifest_.plugins) {
        const PluginInfo& own = *opened_.Find(plugin.key);
        if (EmittedSchema(*own.schema) != EmittedSchema(*plugin.schema)) {
          return Mismatch("the params of '" + plugin.key + "' differ");
        }
        if (own.capabilities.declared != plugin.capabilities.declared ||
            (own.capabilities.declared && config::EmitYaml(CapabilitiesToNode(own.capabilities)) !=
                                              config::EmitYaml(CapabilitiesToNode(plugin.capabilities)))) {
          return Mismatch("the capabilities of '" + plugin.key + "' differ");
        }
      }
    }
    return util::Status::Ok();
  }

  const std::string path_;
  const std::string real_path_;
  const std::string manifest_path_;
  const Manifest manifest_;
  const bool verify_;
  std::mutex mutex_;
  bool tried_ = false;
  util::Status status_;
  Registry opened_;  // what the library itself registered
};

// `schema` (a manifest's, whose rules have no check: ParamRule) with each rule, at every depth,
// checked by the library through `lazy` (LazyLibrary::CheckRule), so that resolving a config
// against the manifest runs the cross-field rules too, opening the library only for them.
std::shared_ptr<const config::ParamSchema> WithLibraryRuleChecks(const config::ParamSchema& schema,
                                                                 const std::shared_ptr<LazyLibrary>& lazy,
                                                                 const std::string& key,
                                                                 const std::vector<std::string>& nested) {
  auto out = std::make_shared<config::ParamSchema>();
  out->allow_unknown_keys = schema.allow_unknown_keys;
  for (config::ParamSpec spec : schema.specs()) {
    if (spec.nested != nullptr) {
      std::vector<std::string> below = nested;
      below.push_back(spec.name);
      spec.nested = WithLibraryRuleChecks(*spec.nested, lazy, key, below);
    }
    out->Add(std::move(spec));
  }
  for (std::size_t i = 0; i < schema.rules().size(); ++i) {
    config::ParamRule rule = schema.rules()[i];
    rule.check = [lazy, key, nested, i, description = rule.description](const config::ConfigNode& resolved) {
      return lazy->CheckRule(key, nested, i, description, resolved);
    };
    out->AddRule(std::move(rule));
  }
  return out;
}

}  // namespace

util::Result<std::string> Loader::RealPathIfNew(const std::string& path, const Registry& registry) const {
  std::error_code error;
  if (!fs::exists(path, error)) return LibraryError(util::StatusCode::kNotFound, path, "file not found");
  const fs::path real_path = fs::canonical(path, error);
  if (error) return LibraryError(util::StatusCode::kIoError, path, "cannot resolve the path: " + error.message());
  for (const LoadedLibrary& loaded : libraries_) {
    if (loaded.real_path == real_path.string() && loaded.registry == &registry) return std::string();
  }
  return real_path.string();
}

util::Status Loader::LoadLibrary(const std::string& path, Registry& registry) {
  util::Result<std::string> resolved = RealPathIfNew(path, registry);
  if (!resolved.ok()) return resolved.status();
  if (resolved->empty()) return util::Status::Ok();  // already in this registry
  const std::string real_path = *resolved;
  Registry staging;
  LoadedLibrary loaded;
  PV_RETURN_IF_ERROR(OpenLibrary(path, real_path, staging, loaded.family));
  loaded.path = path;
  loaded.real_path = real_path;
  loaded.keys = staging.Keys();
  loaded.registry = &registry;
  util::Status merged = registry.Merge(std::move(staging));
  if (!merged.ok()) return LibraryError(merged.code(), path, merged.message());
  libraries_.push_back(std::move(loaded));
  return util::Status::Ok();
}

util::Status Loader::DescribeLibrary(const std::string& path, Registry& registry, bool verify) {
  util::Result<std::string> resolved = RealPathIfNew(path, registry);
  if (!resolved.ok()) return resolved.status();
  if (resolved->empty()) return util::Status::Ok();  // already in this registry
  const std::string real_path = *resolved;
  const std::string manifest_path = ManifestPathFor(path);
  std::error_code error;
  if (!fs::exists(manifest_path, error)) {
    return LibraryError(util::StatusCode::kNotFound, path,
                        "no manifest '" + manifest_path +
                            "' beside it (a plugin library is described by its manifest before it is opened; "
                            "posevote_add_plugin_library writes it at build time, posevote_plugin_manifest LIBRARY "
                            "MANIFEST writes one)");
  }
  if (verify) PV_RETURN_IF_ERROR(CheckPluginPathTrusted(manifest_path, /*is_folder=*/false));
  util::Result<Manifest> manifest = ReadManifest(manifest_path);
  if (!manifest.ok()) return LibraryError(manifest.status().code(), path, manifest.status().message());
  const std::string file_name = fs::path(path).filename().string();
  if (manifest->library != file_name) {
    return LibraryError(util::StatusCode::kFailedPrecondition, path,
                        "its manifest '" + manifest_path + "' describes '" + manifest->library + "', not '" +
                            file_name + "'");
  }
  const std::string mismatch = AbiMismatch(manifest->abi.View(), HostAbi(manifest->abi.family.c_str()));
  if (!mismatch.empty()) {
    return LibraryError(util::StatusCode::kAbiMismatch, path,
                        "ABI mismatch (manifest '" + manifest_path + "'): " + mismatch +
                            "; rebuild it against this posevote");
  }

  LoadedLibrary loaded;
  loaded.path = path;
  loaded.real_path = real_path;
  loaded.manifest = manifest_path;
  loaded.family = manifest->abi.family;
  loaded.registry = &registry;
  auto lazy = std::make_shared<LazyLibrary>(path, real_path, manifest_path, *manifest, verify);
  Registry staging;
  for (const ManifestPlugin& plugin : manifest->plugins) {
    PluginInfo info;
    info.key = plugin.key;
    info.description = plugin.description;
    info.schema = WithLibraryRuleChecks(*plugin.schema, lazy, plugin.key, {});
    info.capabilities = plugin.capabilities;
    info.factory = [lazy, key = plugin.key](const config::ConfigNode& params) { return lazy->Create(key, params); };
    info.library = path;
    util::Status added = staging.Add(std::move(info));
    if (!added.ok()) return LibraryError(added.code(), path, "manifest '" + manifest_path + "': " + added.message());
  }
  loaded.keys = staging.Keys();
  util::Status merged = registry.Merge(std::move(staging));
  if (!merged.ok()) return LibraryError(merged.code(), path, merged.message());
  libraries_.push_back(std::move(loaded));
  return util::Status::Ok();
}

util::Result<Manifest> MakeManifest(const std::string& path) {
  Registry registry;
  Loader loader;
  PV_RETURN_IF_ERROR(loader.LoadLibrary(path, registry));
  Manifest manifest;
  manifest.library = fs::path(path).filename().string();
  const std::string family = loader.libraries().front().family;
  manifest.abi = ManifestAbi::From(HostAbi(family.c_str()));
  util::Result<std::string> hash = util::Sha256OfFile(path);
  if (!hash.ok()) return hash.status();
  manifest.sha256 = *hash;
  for (const PluginInfo* info : registry.List()) {
    manifest.plugins.push_back({info->key, info->description, info->schema, info->capabilities});
  }
  return manifest;
}

util::Status Loader::LoadFolders(const std::vector<std::string>& folders, Registry& registry) {
  const bool check_trust = !options_.allow_untrusted && !UntrustedPluginsAllowedByEnvironment();
  std::vector<util::Status> failures;
  std::set<std::string> loaded_names;  // file names loaded from an earlier folder
  for (const std::string& folder : folders) {
    if (folder.empty()) continue;
    // A relative entry is refused before anything resolves it against the current directory.
    if (check_trust && !fs::path(folder).is_absolute()) {
      failures.push_back(CheckPluginPathTrusted(folder, /*is_folder=*/true));
      continue;
    }
    std::error_code error;
    if (!fs::is_directory(folder, error)) continue;
    if (check_trust) {
      util::Status trusted = CheckPluginPathTrusted(folder, /*is_folder=*/true);
      if (!trusted.ok()) {
        failures.push_back(std::move(trusted));
        continue;
      }
    }
    std::vector<fs::path> files;
    for (fs::directory_iterator it(folder, error), end; !error && it != end; it.increment(error)) {
      if (IsPluginFileName(it->path().filename().string()) && !it->is_directory(error)) files.push_back(it->path());
    }
    if (error) {
      failures.push_back(util::IoError("plugin folder '" + folder + "': cannot be read: " + error.message()));
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& file : files) {
      const std::string name = file.filename().string();
      if (loaded_names.contains(name)) continue;
      if (check_trust) {
        util::Status trusted = CheckPluginPathTrusted(file.string(), /*is_folder=*/false);
        if (!trusted.ok()) {
          failures.push_back(std::move(trusted));
          continue;
        }
      }
      util::Status status = DescribeLibrary(file.string(), registry, check_trust);
      if (status.ok()) {
        loaded_names.insert(name);
      } else {
        failures.push_back(std::move(status));
      }
    }
  }
  if (failures.empty()) return util::Status::Ok();
  std::vector<std::string> lines;
  for (const util::Status& failure : failures) lines.push_back(failure.message());
  return {failures.front().code(), util::Join(lines, "\n")};
}

std::vector<std::string> PluginSearchPath(const std::vector<std::string>& config_plugin_path) {
  std::vector<std::string> candidates = config_plugin_path;
  if (const char* env = std::getenv("POSEVOTE_PLUGIN_PATH"); env != nullptr) {
    for (std::string& folder : util::Split(env, ':')) candidates.push_back(std::move(folder));
  }
  candidates.emplace_back(POSEVOTE_BUILD_PLUGIN_DIR);
  candidates.emplace_back(POSEVOTE_INSTALL_PLUGIN_DIR);

  std::vector<std::string> search_path;
  std::vector<fs::path> identities;  // what each entry of search_path resolves to
  for (const std::string& candidate : candidates) {
    if (candidate.empty()) continue;
    const std::string folder = NormalizeFolder(candidate);
    // A relative entry stays as written (LoadFolders refuses it): it is never resolved against
    // the current directory, not even to compare it with the others.
    std::error_code error;
    fs::path identity = fs::path(folder).is_absolute() ? fs::weakly_canonical(folder, error) : fs::path(folder);
    if (error || identity.empty()) identity = fs::path(folder).lexically_normal();
    if (std::find(identities.begin(), identities.end(), identity) != identities.end()) continue;
    identities.push_back(std::move(identity));
    search_path.push_back(folder);
  }
  return search_path;
}

}  // namespace posevote::plugin
