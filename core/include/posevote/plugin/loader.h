// Loader: finds plugin libraries and loads them into a Registry.
//
// Libraries are opened with RTLD_NOW | RTLD_LOCAL and are never closed: objects created by a
// library's factories may live anywhere in the process, so a library stays loaded for the
// life of the process. Loading the same file twice is a no-op.
//
// Search path, in order (ARCHITECTURE §3): the config's `plugin_path`, then the folders in
// POSEVOTE_PLUGIN_PATH (colon-separated), then the build tree's plugin folder, then the
// install prefix's. In each folder every file named libposevote_*.so is a plugin library;
// a family found in an earlier folder hides the same file name in later ones.
// Thread-safety: a Loader is used from one thread at a time.
#pragma once

#include <string>
#include <vector>

#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::plugin {

struct LoadedLibrary {
  std::string path;    // as opened
  std::string family;  // from its ABI record
  std::vector<std::string> keys;  // what it registered
};

class Loader {
 public:
  // Loads one library file into `registry`. Failure modes, each naming the file:
  //   kNotFound            the file does not exist
  //   kParseError          not a loadable shared library (dlopen's message is included)
  //   kNotFound            no posevote_plugin_abi / posevote_plugin_register symbol
  //   kAbiMismatch         the ABI record differs from the framework's (says what differs)
  //   kInternal            the register function reported failure (its message is included)
  //   kAlreadyExists       a key it registers is already registered (names both libraries)
  // On failure the registry is unchanged.
  util::Status LoadLibrary(const std::string& path, Registry& registry);

  // Loads every plugin library in `folders` (see the search rules above). A folder that does
  // not exist is skipped. Every library failure is reported in the returned Status (all of
  // them, one per line); libraries that loaded stay loaded.
  util::Status LoadFolders(const std::vector<std::string>& folders, Registry& registry);

  const std::vector<LoadedLibrary>& libraries() const { return libraries_; }

 private:
  std::vector<LoadedLibrary> libraries_;
};

// The search path: `config_plugin_path`, then POSEVOTE_PLUGIN_PATH, then the build tree's
// plugin folder, then the install prefix's (both fixed at compile time).
std::vector<std::string> PluginSearchPath(const std::vector<std::string>& config_plugin_path);

}  // namespace posevote::plugin
