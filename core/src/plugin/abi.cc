#include "posevote/plugin/abi.h"

#include <string_view>
#include <vector>

#include "posevote/util/strings.h"

namespace posevote::plugin {

namespace {
std::string Differs(std::string_view field, const std::string& library, const std::string& host) {
  return std::string(field) + " " + library + " (library) vs " + host + " (framework)";
}
const char* OrNull(const char* text) { return text == nullptr ? "(null)" : text; }
}  // namespace

PosevotePluginAbi HostAbi(const char* family) {
  const PosevotePluginAbi host = POSEVOTE_PLUGIN_ABI_INITIALIZER(family);
  return host;
}

std::string AbiMismatch(const PosevotePluginAbi& library, const PosevotePluginAbi& host) {
  if (library.abi_version != host.abi_version) {
    return Differs("abi_version", std::to_string(library.abi_version), std::to_string(host.abi_version));
  }
  struct Field {
    std::string_view name;
    std::uint32_t PosevotePluginAbi::*member;
  };
  static constexpr Field kFields[] = {
      {"cxx11_abi", &PosevotePluginAbi::cxx11_abi},
      {"sizeof(std::string)", &PosevotePluginAbi::sizeof_string},
      {"sizeof(Registry)", &PosevotePluginAbi::sizeof_registry},
      {"sizeof(PluginInfo)", &PosevotePluginAbi::sizeof_plugin_info},
      {"sizeof(ConfigNode)", &PosevotePluginAbi::sizeof_config_node},
  };
  std::vector<std::string> differences;
  for (const Field& field : kFields) {
    if (library.*field.member != host.*field.member) {
      differences.push_back(
          Differs(field.name, std::to_string(library.*field.member), std::to_string(host.*field.member)));
    }
  }
  const std::string_view library_compiler = OrNull(library.compiler);
  const std::string_view host_compiler = OrNull(host.compiler);
  if (!differences.empty() && library_compiler != host_compiler) {
    differences.push_back(
        Differs("compiler", "'" + std::string(library_compiler) + "'", "'" + std::string(host_compiler) + "'"));
  }
  return util::Join(differences, "; ");
}

}  // namespace posevote::plugin
