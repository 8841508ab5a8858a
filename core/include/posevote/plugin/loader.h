// Loader: finds plugin libraries and loads them into a Registry.
//
// Two ways in. LoadLibrary(path) opens a library at once (tests, posevote_plugin_manifest).
// LoadFolders, the search path's way, opens nothing: it reads each library's manifest
// (plugin/manifest.h) and registers what the manifest lists, with factories that open the
// library on the first Create of any of its plugins, after checking that the file still passes
// the trust checks, that its SHA-256 is the manifest's, and (once opened) that it registers the
// keys and param schemas the manifest lists (docs/plugins.md, "Manifests"). A manifest lists a
// schema's cross-field rules (OptionsSchema::Rule) but they are code: the registered schema's
// rules open the library when they are checked, that is when a config that sets the plugin's
// params resolves with every param in range (check-config, dump-config, run). So listing plugins
// never runs plugin code; validating a config runs it only for those rules; composing a pipeline
// runs it.
//
// Libraries are opened with RTLD_NOW | RTLD_LOCAL and are never closed: objects created by a
// library's factories may live anywhere in the process, so a library stays loaded for the
// life of the process (a library that failed to load stays mapped too; nothing of it is
// registered). Loading the same file (same real path, so a symlink counts as its target) into
// the same registry twice is a no-op; loading it into another registry registers its plugins
// there as well.
//
// A library's register function fills a staging Registry; its entries are stamped with the
// library's path (PluginInfo::library) and merged into the target registry only when all of
// them can be, so a failing library leaves the registry unchanged.
//
// Search path, in order (docs/architecture.md §3): the config's `plugin_path`, then the folders in
// POSEVOTE_PLUGIN_PATH (colon-separated), then the build tree's plugin folder, then the
// install prefix's. In each folder every file named libposevote_*.so is a plugin library;
// a file name loaded from an earlier folder hides the same file name in later ones.
// Trust (docs/plugins.md, "Security model"): LoadFolders uses a search-path entry only if it is
// an absolute path, and it and each library file in it (after following symlinks) are owned by
// root or the invoking user and are not writable by group or others, as ssh (StrictModes) and
// sudo check their files. Anything else is refused with the path and the reason, unless
// LoaderOptions::allow_untrusted or POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1. Parent folders are not
// checked. LoadLibrary, given a file by its caller, does not check.
//
// Thread-safety: a Loader is used from one thread at a time, and nobody may read a registry
// while a Loader adds to it.
#pragma once

#include <string>
#include <vector>

#include "posevote/plugin/manifest.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::plugin {

struct LoadedLibrary {
  std::string path;                    // as given to LoadLibrary; also stamped on its PluginInfo::library
  std::string real_path;               // canonical path: the file's identity
  std::string family;                  // from its ABI record (or its manifest's)
  std::string manifest;                // the manifest it was described by; empty for LoadLibrary
  std::vector<std::string> keys;       // what it registered, sorted
  const Registry* registry = nullptr;  // where it was loaded into (not owned)
};

struct LoaderOptions {
  // Load search-path entries and libraries that fail the trust checks. The CLI's global flag
  // --allow-untrusted-plugins sets the environment variable below. POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 in the environment, read at
  // each LoadFolders call, does the same.
  bool allow_untrusted = false;
};

// OK when `path` may be used as a plugin folder (`is_folder`) or library file: absolute, owned
// by root or the invoking user (getuid()), not writable by group or others, all checked on the
// path with symlinks followed (stat). Otherwise kFailedPrecondition:
// "plugin folder '<path>': not trusted: <reason>; <what to do>" ("plugin library" for a file),
// where the reason is one of "not an absolute path (...)", "owned by uid N, not by root or
// the invoking user (uid M)", "writable by group (mode 0775)", "writable by others (mode
// 0757)"; kIoError when it cannot be examined.
util::Status CheckPluginPathTrusted(const std::string& path, bool is_folder);

// True when POSEVOTE_ALLOW_UNTRUSTED_PLUGINS=1 is in the environment (what --allow-untrusted-plugins
// sets): the trust checks above are then skipped, by the loader and by whoever else opens a library.
bool UntrustedPluginsAllowedByEnvironment();

class Loader {
 public:
  Loader() = default;
  explicit Loader(LoaderOptions options) : options_(options) {}

  // Loads one library file into `registry`. Failure modes, each message of the form
  // "plugin library '<path>': <cause>":
  //   kNotFound            the file does not exist
  //   kParseError          not a loadable shared library (dlopen's message is included)
  //   kNotFound            the library itself does not define posevote_plugin_abi and/or
  //                        posevote_plugin_register (the message names the missing ones)
  //   kAbiMismatch         the ABI record differs from the framework's (says what differs)
  //   kInternal            the register function reported failure (its message is included)
  //                        or let an exception escape (caught here)
  //   kAlreadyExists       a key it registers is already registered (names the key and both
  //                        libraries)
  // On failure the registry is unchanged.
  util::Status LoadLibrary(const std::string& path, Registry& registry);

  // Describes one library by the manifest beside it (ManifestPathFor) without opening it: its
  // plugins are registered with lazy factories (see the file comment). `verify` (LoadFolders:
  // unless untrusted plugins are allowed) checks the manifest file's trust, and at the first
  // Create the library's trust, its hash and its schemas. Failures, "plugin library '<path>':
  // <cause>": kNotFound (no library, no manifest), kParseError (a manifest that does not parse,
  // naming the field), kFailedPrecondition (an untrusted manifest; a manifest of another file),
  // kAbiMismatch (the manifest's ABI record), kAlreadyExists (a duplicate key). At the first
  // Create (the factory's Status): kFailedPrecondition "does not match its manifest '<m>': the
  // file's sha256 is X, the manifest says Y" (also for other keys or params), or any failure of
  // LoadLibrary. On failure the registry is unchanged.
  util::Status DescribeLibrary(const std::string& path, Registry& registry, bool verify = true);

  // Describes every plugin library in `folders` (see the search rules above; files in a folder
  // are described in file-name order). An empty entry and an absolute folder that does not exist
  // are skipped. A relative entry and an untrusted folder or library file are refused (see
  // CheckPluginPathTrusted; nothing of them is loaded) unless untrusted plugins are allowed.
  // Every failure (a library, a refused entry or file, or a folder that cannot be read) is
  // reported in the returned Status, one line each in load order; its code is that of the
  // first failure. Libraries that loaded stay loaded and registered.
  util::Status LoadFolders(const std::vector<std::string>& folders, Registry& registry);

  // Every library this Loader loaded, in load order.
  const std::vector<LoadedLibrary>& libraries() const { return libraries_; }

  const LoaderOptions& options() const { return options_; }
  void set_options(const LoaderOptions& options) { options_ = options; }

 private:
  // The canonical path of `path`, or "" when this Loader already put that file into `registry`.
  // kNotFound / kIoError "plugin library '<path>': ...".
  util::Result<std::string> RealPathIfNew(const std::string& path, const Registry& registry) const;

  LoaderOptions options_;
  std::vector<LoadedLibrary> libraries_;
};

// Opens the library at `path` (LoadLibrary) and describes what it registered: the manifest
// posevote_plugin_manifest writes beside a library at build time.
util::Result<Manifest> MakeManifest(const std::string& path);

// The search path: `config_plugin_path`, then POSEVOTE_PLUGIN_PATH (empty entries ignored; a
// relative entry is kept as written, and LoadFolders refuses it),
// then the build tree's plugin folder, then the install prefix's (both fixed at compile
// time). Entries are lexically normalised ("a/./b/" → "a/b"); an entry naming the same folder
// as an earlier one (after resolving symlinks of the parts that exist) is dropped.
std::vector<std::string> PluginSearchPath(const std::vector<std::string>& config_plugin_path);

}  // namespace posevote::plugin
