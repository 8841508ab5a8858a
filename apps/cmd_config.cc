// check-config, dump-config and plugins.
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli_util.h"
#include "commands.h"
#include "posevote/config/node.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/util/strings.h"

namespace posevote::apps {

namespace {

struct ConfigArgs {
  std::string file;
  std::vector<std::string> overrides;
  bool compose = false;
};

void AddConfigArgs(CLI::App* cmd, ConfigArgs& args) {
  cmd->add_option("file", args.file, "pipeline config (YAML)")->required();
  cmd->add_option("--set", args.overrides, "override a value: --set voter.params.top_k=40 (repeatable)")
      ->take_all()
      ->allow_extra_args(false);
}

// Validates the config against the plugins' manifests (no plugin library is opened). With
// `unchecked` (check-config), also checks from the capabilities the manifests record that each
// stage feeds the next (pipeline::CheckStages), and returns in it the stages whose manifest
// records none. With `compose`, composes the pipeline instead: opens the libraries of its stages
// (after checking them against their manifests), creates the stages, checks that each instance
// reports the capabilities its manifest declares, and makes the same fit checks on the instances.
std::optional<pipeline::LoadedConfig> LoadAndCompose(const ConfigArgs& args, std::vector<std::string>* unchecked) {
  auto loaded = LoadConfigOrReport(args.file, args.overrides);
  if (!loaded || (!args.compose && unchecked == nullptr)) return loaded;
  util::Diagnostics diagnostics;
  bool fits = true;
  if (args.compose) {
    fits = ComposePipeline(loaded->options, diagnostics) != nullptr;
  } else {
    *unchecked = pipeline::CheckStages(loaded->options, Plugins().registry, diagnostics);
    fits = !diagnostics.has_errors();
  }
  PrintDiagnostics(diagnostics, std::cerr);
  if (!fits) return std::nullopt;
  return loaded;
}

}  // namespace

void AddConfigCommands(CLI::App& app, int* exit_code) {
  auto check_args = std::make_shared<ConfigArgs>();
  CLI::App* check = app.add_subcommand("check-config", "validate a pipeline config without running it");
  AddConfigArgs(check, *check_args);
  check->add_flag("--compose", check_args->compose,
                  "also compose the pipeline: opens the stages' plugin libraries (this runs their code), "
                  "creates the stages and checks them against their manifests' capabilities");
  check->callback([check_args, exit_code] {
    std::vector<std::string> unchecked;
    auto loaded = LoadAndCompose(*check_args, &unchecked);
    if (!loaded) {
      *exit_code = kExitUsage;
      return;
    }
    std::cout << check_args->file << ": ok (predictor " << loaded->options.predictor.type << ", voter "
              << loaded->options.voter.type << ", solver " << loaded->options.solver.type
              << (loaded->options.refiner.type.empty() ? "" : ", refiner " + loaded->options.refiner.type) << ")";
    if (check_args->compose) {
      std::cout << "; stages composed\n";
    } else if (unchecked.empty()) {
      std::cout << "; the stages fit (checked from their manifests; --compose also creates them)\n";
    } else {
      std::cout << "; not checked whether these stages fit the others, their manifests record no capabilities "
                   "(written by an older posevote_plugin_manifest, or the plugin declares none; rebuild the plugin, "
                   "or run check-config --compose): "
                << util::Join(unchecked, "; ") << "\n";
    }
    *exit_code = kExitOk;
  });

  auto dump_args = std::make_shared<ConfigArgs>();
  CLI::App* dump = app.add_subcommand("dump-config", "print the fully resolved config, every default filled in");
  AddConfigArgs(dump, *dump_args);
  dump->callback([dump_args, exit_code] {
    auto loaded = LoadAndCompose(*dump_args, nullptr);
    if (!loaded) {
      *exit_code = kExitUsage;
      return;
    }
    std::cout << config::EmitYaml(loaded->resolved);
    *exit_code = kExitOk;
  });

  struct PluginsArgs {
    bool params = false;
    bool json = false;
    std::string kind;
    std::vector<std::string> folders;
  };
  auto plugins_args = std::make_shared<PluginsArgs>();
  CLI::App* plugins = app.add_subcommand("plugins", "list every plugin found: key, library, description");
  plugins->add_flag("--params", plugins_args->params, "also list each plugin's parameters");
  plugins->add_flag("--json", plugins_args->json, "machine-readable output");
  plugins->add_option("--kind", plugins_args->kind, "only plugins of this kind (voter, solver, ...)");
  plugins->add_option("--plugin-path", plugins_args->folders, "extra plugin folders, searched first");
  plugins->callback([plugins_args, exit_code] {
    const bool loaded_all = LoadDefaultPlugins(plugins_args->folders);
    const plugin::Registry& registry = Plugins().registry;
    if (plugins_args->json) {
      nlohmann::json out = nlohmann::json::array();
      for (const plugin::PluginInfo* info : registry.List(plugins_args->kind)) {
        nlohmann::json entry = {{"key", info->key}, {"library", info->library}, {"description", info->description}};
        if (plugins_args->params) entry["params"] = info->schema->Describe(0);
        out.push_back(entry);
      }
      std::cout << out.dump(2) << "\n";
    } else {
      for (const plugin::PluginInfo* info : registry.List(plugins_args->kind)) {
        std::cout << info->key << "  " << info->library << "\n    " << info->description << "\n";
        if (plugins_args->params) std::cout << info->schema->Describe(6);
      }
      if (registry.size() == 0) std::cout << "no plugins found\n";
    }
    *exit_code = loaded_all ? kExitOk : kExitFailure;
  });
}

}  // namespace posevote::apps
