// libposevote_cli_torch.so's side of torch_commands.h: the table, weights import, the torch
// runtime probes of doctor and the process group of a distributed eval. (train: torch_train.cc.)
#include <iostream>
#include <memory>

#include "cli_util.h"
#include "torch_commands.h"
#include "posevote/nn/distributed.h"
#include "posevote/nn/network.h"
#include "posevote/nn/runtime.h"

namespace posevote::apps {

int RunTrain(const TrainArgs& args);  // torch_train.cc

namespace {

int RunImport(const WeightsImportArgs& args) {
  auto loaded = LoadConfigOrReport(args.config, args.overrides);
  if (!loaded) return kExitUsage;
  const pipeline::PipelineOptions& options = loaded->options;
  if (options.predictor.type != "predictor/learned") {
    std::cerr << "error: " << args.config << ": predictor.type: weights import needs predictor/learned, got '"
              << options.predictor.type << "'\n";
    return kExitUsage;
  }
  PluginContext& ctx = Plugins();
  auto net_config = nn::NetworkConfigFromParams(options.predictor.params);
  if (!net_config.ok()) {
    std::cerr << "error: " << args.config << ": predictor.params: " << net_config.status().message() << "\n";
    return kExitUsage;
  }
  auto network = nn::Network::Create(net_config.value(), ctx.registry);
  if (!network.ok()) {
    std::cerr << "error: " << args.config << ": predictor: " << network.status().message() << "\n";
    return kExitUsage;
  }
  auto report = (*network)->ImportReferenceStateDict(args.reference, args.allow_partial);
  if (!report.ok()) {
    std::cerr << "error: " << report.status().message() << "\n";
    return kExitFailure;
  }
  if (args.verbose) {
    for (const std::string& n : report->loaded) std::cout << "loaded: " << n << "\n";
  }
  for (const std::string& n : report->skipped) std::cout << "skipped: " << n << "\n";
  std::cout << report->Summary() << "\n";
  if (util::Status s = (*network)->Save(args.out); !s.ok()) {
    std::cerr << "error: " << s.message() << "\n";
    return kExitFailure;
  }
  std::cout << "wrote " << args.out << (report->complete() ? "" : " (partial import: untrained tensors remain)")
            << "; use it with predictor.params.weights=" << args.out << " (weights_format: posevote)\n";
  return kExitOk;
}

class TorchRankGroup : public RankGroup {
 public:
  explicit TorchRankGroup(std::unique_ptr<nn::ProcessGroup> group) : group_(std::move(group)) {}
  int rank() const override { return group_->rank(); }
  int world_size() const override { return group_->world_size(); }
  bool is_root() const override { return group_->is_root(); }
  util::Result<std::vector<std::string>> GatherToRoot(const std::string& mine, const std::string& phase) override {
    return group_->GatherToRoot(mine, phase);
  }

 private:
  std::unique_ptr<nn::ProcessGroup> group_;
};

util::Result<std::unique_ptr<RankGroup>> JoinGroup(const nn::DistributedOptions& options) {
  auto joined = nn::ProcessGroup::Create(options);
  if (!joined.ok()) return joined.status();
  return std::unique_ptr<RankGroup>(std::make_unique<TorchRankGroup>(std::move(joined).value()));
}

const TorchCommands kCommands = {
    .train = RunTrain,
    .weights_import = RunImport,
    .query_runtime = [] { return nn::QueryTorchRuntime(); },
    .measure_matmul_gflops = [](int n) { return nn::MeasureMatmulGflops(n); },
    .resolve_distributed = [](const nn::DistributedFlags& flags) { return nn::ResolveDistributed(flags); },
    .join_group = JoinGroup,
};

}  // namespace

}  // namespace posevote::apps

extern "C" __attribute__((visibility("default"))) const posevote::apps::TorchCommands* posevote_cli_torch_commands(
    int abi_version, const posevote::plugin::Registry* registry, int* abi_out) {
  namespace apps = posevote::apps;
  if (abi_out != nullptr) *abi_out = apps::kTorchCommandsAbiVersion;
  if (abi_version != apps::kTorchCommandsAbiVersion) return nullptr;
  // Before any torch work: every core for OpenBLAS, one torch thread, the allocator (runtime.h).
  posevote::nn::ConfigureTorchRuntime();
  // predictor/learned creates its components from nn::ComponentRegistry(); plugin factories get
  // no registry, so point it at the command's, which LoadPipelineConfig also fills from the
  // config's plugin_path.
  posevote::nn::SetComponentRegistry(registry);
  return &apps::kCommands;
}
