// The C boundary of a plugin library.
//
// A plugin library (one per family folder, libposevote_<family>.so) exports exactly two
// symbols with C linkage:
//   posevote_plugin_abi       a PosevotePluginAbi record, checked before anything is called;
//   posevote_plugin_register  fills a Registry, returns 0 on success or writes a message to
//                             `error` and returns non-zero. It never lets an exception escape.
// A library defines both with one POSEVOTE_PLUGIN_LIBRARY(...) line.
#pragma once

#include <cstddef>
#include <cstdint>
#include <exception>
#include <string>

#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

// Bump on any change to the types that cross the boundary (Registry, PluginInfo, the kind
// interfaces, the pipeline data types).
#define POSEVOTE_PLUGIN_ABI_VERSION 3

extern "C" {
struct PosevotePluginAbi {
  std::uint32_t abi_version;      // POSEVOTE_PLUGIN_ABI_VERSION when built
  std::uint32_t cxx11_abi;        // _GLIBCXX_USE_CXX11_ABI
  std::uint32_t sizeof_string;    // sizeof(std::string)
  std::uint32_t sizeof_registry;  // sizeof(posevote::plugin::Registry)
  std::uint32_t sizeof_plugin_info;
  std::uint32_t sizeof_config_node;
  const char* compiler;  // __VERSION__
  const char* family;    // "voting", "solvers", ...
};
using PosevoteRegisterFn = int (*)(posevote::plugin::Registry* registry, char* error, std::size_t error_size);
}

namespace posevote::plugin {
// The record of the framework that is running (what a library's record must match). `family`
// is stored as given (not copied): it must outlive the record.
PosevotePluginAbi HostAbi(const char* family = "");
// Empty when compatible, else what differs, "; "-separated, library first:
// "abi_version 2 (library) vs 1 (framework)", "sizeof(std::string) 32 (library) vs 24 (framework)".
// When abi_version differs nothing else is compared (the rest of the record may be laid out
// differently). `compiler` alone is never a mismatch (GCC and Clang share libstdc++'s ABI);
// it is named as the last item when something else differs and the compilers differ too.
// Null `compiler`/`family` pointers are allowed.
std::string AbiMismatch(const PosevotePluginAbi& library, const PosevotePluginAbi& host);

namespace detail {
// Runs `fn(registry)` and converts a non-OK Status or any exception into (non-zero, message).
template <typename Fn>
int RunRegister(Fn&& fn, Registry* registry, char* error, std::size_t error_size) noexcept {
  std::string message;
  try {
    if (registry == nullptr) {
      message = "null registry";
    } else {
      util::Status status = fn(*registry);
      if (status.ok()) return 0;
      message = status.message();
    }
  } catch (const std::exception& e) {
    message = std::string("exception: ") + e.what();
  } catch (...) {
    message = "unknown exception";
  }
  // Cut to the buffer, always terminated.
  if (error != nullptr && error_size > 0) error[message.copy(error, error_size - 1)] = '\0';
  return 1;
}
}  // namespace detail
}  // namespace posevote::plugin

// The initializer of a PosevotePluginAbi record as this translation unit sees the framework:
// used by POSEVOTE_PLUGIN_LIBRARY for a library's record and by HostAbi() for the framework's,
// so that the two are computed the same way.
#define POSEVOTE_PLUGIN_ABI_INITIALIZER(family_name)                                                                \
  {                                                                                                                 \
    POSEVOTE_PLUGIN_ABI_VERSION, _GLIBCXX_USE_CXX11_ABI, sizeof(std::string), sizeof(::posevote::plugin::Registry), \
        sizeof(::posevote::plugin::PluginInfo), sizeof(::posevote::config::ConfigNode), __VERSION__, family_name    \
  }

// Defines the two exported symbols. `register_function` is a function
// `posevote::util::Status f(posevote::plugin::Registry&)` in the library.
#define POSEVOTE_PLUGIN_LIBRARY(family_name, register_function)                                     \
  extern "C" __attribute__((visibility("default"))) const PosevotePluginAbi posevote_plugin_abi =   \
      POSEVOTE_PLUGIN_ABI_INITIALIZER(family_name);                                                 \
  extern "C" __attribute__((visibility("default"))) int posevote_plugin_register(                   \
      ::posevote::plugin::Registry* registry, char* error, std::size_t error_size) {                \
    return ::posevote::plugin::detail::RunRegister(register_function, registry, error, error_size); \
  }
