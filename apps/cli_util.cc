#include "cli_util.h"

#include <iostream>

#ifdef POSEVOTE_WITH_TORCH
#include "posevote/nn/network.h"
#endif

namespace posevote::apps {

PluginContext& Plugins() {
  static PluginContext* context = [] {
    auto* c = new PluginContext();  // never destroyed: plugins outlive main
#ifdef POSEVOTE_WITH_TORCH
    // predictor/learned creates its components from nn::ComponentRegistry(); plugin factories get
    // no registry, so point it at this one, which LoadPipelineConfig also fills from the config's
    // plugin_path.
    nn::SetComponentRegistry(&c->registry);
#endif
    return c;
  }();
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

std::unique_ptr<pipeline::Pipeline> ComposePipelineOrReport(const std::string& path,
                                                            const std::vector<std::string>& overrides) {
  auto loaded = LoadConfigOrReport(path, overrides);
  if (!loaded) return nullptr;
  util::Diagnostics diagnostics;
  auto composed = pipeline::Pipeline::Compose(loaded->options, Plugins().registry, diagnostics);
  PrintDiagnostics(diagnostics, std::cerr);
  return composed;
}

}  // namespace posevote::apps
