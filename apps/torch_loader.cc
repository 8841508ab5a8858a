// The executable's side of torch_commands.h: finding and opening libposevote_cli_torch.so.
#include <dlfcn.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <utility>

#include "cli_util.h"
#include "posevote/plugin/loader.h"
#include "torch_commands.h"

namespace posevote::apps {

namespace {

#ifdef POSEVOTE_WITH_TORCH
// POSEVOTE_CLI_TORCH_LIBRARY, else POSEVOTE_CLI_TORCH_RELATIVE_PATH (apps/CMakeLists.txt: the
// library's path relative to the executable's folder, the same in the build tree and an install)
// from the folder of /proc/self/exe.
std::string LibraryPath() {
  if (const char* env = std::getenv("POSEVOTE_CLI_TORCH_LIBRARY"); env != nullptr && *env != '\0') return env;
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return POSEVOTE_CLI_TORCH_RELATIVE_PATH;  // relative: dlopen then fails and says so
  return (exe.parent_path() / POSEVOTE_CLI_TORCH_RELATIVE_PATH).lexically_normal().string();
}

struct Loaded {
  const TorchCommands* commands = nullptr;
  std::string error;
};

Loaded OpenLibrary() {
  const std::string path = LibraryPath();
  // The plugins' trust rule (docs/plugins.md, "Security model") applies to this library too:
  // its folder and the file must be absolute and owned by root or the user, and not writable by
  // group or others, unless untrusted plugins are allowed.
  // (A missing file is left to dlopen, whose message names it.)
  std::error_code exists_error;
  if (!plugin::UntrustedPluginsAllowedByEnvironment() && std::filesystem::exists(path, exists_error)) {
    for (const auto& [entry, is_folder] :
         {std::pair{std::filesystem::path(path).parent_path().string(), true}, std::pair{path, false}}) {
      if (util::Status trusted = plugin::CheckPluginPathTrusted(entry, is_folder); !trusted.ok()) {
        return {nullptr, "posevote's LibTorch commands library: " + trusted.message()};
      }
    }
  }
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);  // never closed (torch_commands.h)
  if (handle == nullptr) {
    const char* why = dlerror();
    return {nullptr, "cannot load posevote's LibTorch commands library: " + std::string(why ? why : path)};
  }
  using Entry = decltype(&posevote_cli_torch_commands);
  auto entry = reinterpret_cast<Entry>(dlsym(handle, "posevote_cli_torch_commands"));
  if (entry == nullptr) return {nullptr, path + ": not posevote's LibTorch commands library (no posevote_cli_torch_commands)"};
  int abi = 0;
  const TorchCommands* commands = entry(kTorchCommandsAbiVersion, &Plugins().registry, &abi);
  if (commands == nullptr) {
    return {nullptr, path + ": LibTorch commands library of interface version " + std::to_string(abi) +
                         ", this posevote needs version " + std::to_string(kTorchCommandsAbiVersion) +
                         " (a library from another build)"};
  }
  return {commands, ""};
}
#endif

}  // namespace

const TorchCommands* LoadTorchCommands(std::string* error) {
#ifdef POSEVOTE_WITH_TORCH
  static const Loaded loaded = OpenLibrary();
  if (loaded.commands == nullptr && error != nullptr) *error = loaded.error;
  return loaded.commands;
#else
  if (error != nullptr) *error = "this posevote was built without LibTorch";
  return nullptr;
#endif
}

bool MayJoinProcessGroup(const nn::DistributedFlags& flags) {
  const nn::DistributedFlags unset;
  return !flags.url.empty() || flags.world_size != unset.world_size || flags.rank != unset.rank ||
         flags.backend != unset.backend || flags.timeout_s != unset.timeout_s || std::getenv("WORLD_SIZE") != nullptr;
}

const TorchCommands* TorchCommandsOrReport(const std::string& command) {
  std::string error;
  const TorchCommands* commands = LoadTorchCommands(&error);
  if (commands == nullptr) std::cerr << "error: " << command << ": " << error << "\n";
  return commands;
}

}  // namespace posevote::apps
