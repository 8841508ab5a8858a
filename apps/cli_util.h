// Helpers shared by the subcommands: loading plugins and configs with diagnostics printed the
// same way everywhere.
#pragma once

#include <CLI/CLI.hpp>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "posevote/io/model_check.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/plugin/loader.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"

namespace posevote::apps {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

// The process-wide plugin state: libraries stay loaded for the life of the process. With torch,
// its registry is also nn::ComponentRegistry() once the torch commands library is loaded
// (torch_commands.h; ComposePipeline loads it for predictor/learned), so predictor/learned finds
// the components of the config's plugin_path.
struct PluginContext {
  plugin::Loader loader;
  plugin::Registry registry;
};
PluginContext& Plugins();

// Loads the plugin libraries of the default search path (POSEVOTE_PLUGIN_PATH, build tree,
// install prefix); failures are printed to stderr and returned as false.
bool LoadDefaultPlugins(const std::vector<std::string>& extra_folders = {});

// Loads and validates a pipeline config; prints all diagnostics to stderr.
std::optional<pipeline::LoadedConfig> LoadConfigOrReport(const std::string& path,
                                                         const std::vector<std::string>& overrides);

// Pipeline::Compose with the process's registry. A predictor with component params
// (predictor/learned: backbones, fusion blocks, head) creates them from nn::ComponentRegistry();
// in torch builds the torch commands library is loaded first, which points that at this registry
// (torch is loaded by the predictor then anyway). Every command composes through this.
std::unique_ptr<pipeline::Pipeline> ComposePipeline(const pipeline::PipelineOptions& options,
                                                    util::Diagnostics& diagnostics);

// LoadConfigOrReport, then ComposePipeline; nullptr (diagnostics printed) when either fails.
std::unique_ptr<pipeline::Pipeline> ComposePipelineOrReport(const std::string& path,
                                                            const std::vector<std::string>& overrides);

void PrintDiagnostics(const util::Diagnostics& diagnostics, std::ostream& os);

// --scale S (metres per PLY unit; giving it sets options->scale_given, so that the model check
// refuses nothing by its extent) and, with `center`, --center (io/model_check.h).
void AddModelCheckOptions(CLI::App* cmd, io::ModelCheckOptions* options, bool center);

// io::ReadCheckedModel with the report printed to stdout; nullopt (the error or the refusal
// printed to stderr, `*exit_code` set to 1) when the model cannot be read or is refused.
std::optional<io::CheckedModel> ReadCheckedModelOrReport(const std::string& path, const io::ModelCheckOptions& options,
                                                         int* exit_code);

// The warnings of the model checks of a dataset's models (io::ReadDatasetModel), one line each
// ("warning: FILE: ...") to stderr, before the first frame.
void PrintModelWarnings(const std::vector<io::ModelReport>& reports);

}  // namespace posevote::apps
