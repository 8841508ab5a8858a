#include "cli_util.h"

#include <algorithm>
#include <iostream>

#include "torch_commands.h"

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

std::unique_ptr<pipeline::Pipeline> ComposePipeline(const pipeline::PipelineOptions& options,
                                                    util::Diagnostics& diagnostics) {
  PluginContext& ctx = Plugins();
#ifdef POSEVOTE_WITH_TORCH
  const plugin::PluginInfo* predictor = ctx.registry.Find(options.predictor.type);
  const auto takes_components = [](const config::ParamSpec& spec) {
    return spec.type == config::ParamType::kComponent || spec.type == config::ParamType::kComponentList;
  };
  if (predictor != nullptr && std::any_of(predictor->schema->specs().begin(), predictor->schema->specs().end(),
                                          takes_components)) {
    std::string error;
    if (LoadTorchCommands(&error) == nullptr) {
      std::cerr << "warning: " << error << "; " << options.predictor.type
                << " takes its components from the default plugin search path\n";
    }
  }
#endif
  return pipeline::Pipeline::Compose(options, ctx.registry, diagnostics);
}

std::unique_ptr<pipeline::Pipeline> ComposePipelineOrReport(const std::string& path,
                                                            const std::vector<std::string>& overrides) {
  auto loaded = LoadConfigOrReport(path, overrides);
  if (!loaded) return nullptr;
  util::Diagnostics diagnostics;
  auto composed = ComposePipeline(loaded->options, diagnostics);
  PrintDiagnostics(diagnostics, std::cerr);
  return composed;
}

void AddModelCheckOptions(CLI::App* cmd, io::ModelCheckOptions* options, bool center) {
  cmd->add_option_function<double>(
         "--scale",
         [options](double scale) {
           options->scale = scale;
           options->scale_given = true;
         },
         "metres per PLY unit (default 0.001: millimetres, as BOP models; a model under 5 mm or over 5 m across "
         "is refused unless --scale is given)")
      ->check(CLI::PositiveNumber);
  if (center) {
    cmd->add_flag("--center", options->center,
                  "move the model's origin to its bounding-box centre (BOP models are centred there)");
  }
}

std::optional<io::CheckedModel> ReadCheckedModelOrReport(const std::string& path, const io::ModelCheckOptions& options,
                                                         int* exit_code) {
  util::Result<io::CheckedModel> model = io::ReadCheckedModel(path, options);
  if (!model.ok()) {
    std::cerr << "error: " << model.status().ToString() << "\n";
    *exit_code = kExitFailure;
    return std::nullopt;
  }
  std::cout << io::FormatModelReport(model->report) << std::flush;
  if (!model->report.ok()) {
    std::cerr << "error: " << model->report.status().ToString() << "\n";
    *exit_code = kExitFailure;
    return std::nullopt;
  }
  return std::move(model).value();
}

void PrintModelWarnings(const std::vector<io::ModelReport>& reports) {
  for (const io::ModelReport& report : reports) {
    for (const std::string& warning : report.warnings) {
      std::cerr << "warning: " << report.file << ": " << warning << "\n";
    }
  }
}

}  // namespace posevote::apps
