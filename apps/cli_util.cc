#include "cli_util.h"

#include <iostream>

namespace posevote::apps {

PluginContext& Plugins() {
  static PluginContext* context = new PluginContext();  // never destroyed: plugins outlive main
  return *context;
}

bool LoadDefaultPlugins(const std::vector<std::string>& extra_folders) {
  PluginContext& ctx = Plugins();
  const util::Status status = ctx.loader.LoadFolders(plugin::PluginSearchPath(extra_folders), ctx.registry);
  if (!status.ok()) {
    std::cerr << "error: " << status.message() << "\n";
    return false;
  }
  return true;
}

void PrintDiagnostics(const util::Diagnostics& diagnostics, std::ostream& os) {
  diagnostics.Print(os);
  if (diagnostics.num_errors() > 1) os << diagnostics.num_errors() << " errors\n";
}

std::optional<pipeline::LoadedConfig> LoadConfigOrReport(const std::string& path,
                                                         const std::vector<std::string>& overrides) {
  PluginContext& ctx = Plugins();
  util::Diagnostics diagnostics;
  auto loaded = pipeline::LoadPipelineConfig(path, overrides, ctx.loader, ctx.registry, diagnostics);
  PrintDiagnostics(diagnostics, std::cerr);
  return loaded;
}

}  // namespace posevote::apps
