// The parts of the posevote command line that need LibTorch: `train`, `weights import`, the
// torch half of `doctor`, the process group of a distributed `eval`, and pointing
// nn::ComponentRegistry() at the command's plugin registry. They live in libposevote_cli_torch.so
// (torch builds only: apps/torch_commands.cc, apps/torch_train.cc), which the executable opens
// with dlopen only when a command needs it, so every other command starts without loading torch
// (about 1 s of CPU per invocation; docs/reliability.md, "CI cost"). The executable registers
// these commands' options itself (help and argument errors need no torch) and calls in through
// the table below; this header includes no torch header, and the executable links no torch
// library. The library resolves the executable's posevote::apps functions (Plugins(),
// LoadConfigOrReport, ...) from the executable itself (apps/posevote.dynamic-list), so there is
// one plugin registry per process.
//
// Where the library is: POSEVOTE_CLI_TORCH_LIBRARY when set (a path), else
// lib/posevote/libposevote_cli_torch.so beside the executable's bin/ folder: the build tree's
// build/bin -> build/lib/posevote, and an installed PREFIX/bin -> PREFIX/LIBDIR/posevote, next to
// the plugin folder. It is opened RTLD_NOW | RTLD_LOCAL and never closed.
//
// BLAS: the executable's first NEEDED library is OpenBLAS (apps/CMakeLists.txt, docs/blas.md),
// so torch's sgemm_, bound when the library brings torch in, resolves there too.
// Thread-safety: LoadTorchCommands is called from the main thread.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "posevote/nn/distributed.h"  // torch-free: DistributedFlags, DistributedOptions
#include "posevote/nn/runtime.h"      // torch-free: TorchRuntimeInfo
#include "posevote/plugin/registry.h"
#include "posevote/util/status.h"

namespace posevote::apps {

// posevote train's command line (apps/cmd_train.cc registers it, apps/torch_train.cc runs it).
struct TrainArgs {
  std::string config;
  std::string dataset;
  std::string split = "train";
  std::string out;
  int epochs = 0;  // 0 = the config's train.epochs
  bool resume = false;
  bool profile = false;  // print where each epoch's steps spent their time
  std::string recalibrate_bn;  // weights to recalibrate instead of training
  std::vector<std::string> overrides;
  nn::DistributedFlags dist;   // data-parallel training (docs/scale-out.md)
};

// posevote weights import's command line (apps/cmd_weights.cc).
struct WeightsImportArgs {
  std::string config;
  std::string reference;
  std::string out;
  std::vector<std::string> overrides;
  bool allow_partial = false;
  bool verbose = false;
};

// A joined process group (nn::ProcessGroup inside the library) as the executable uses it.
class RankGroup {
 public:
  virtual ~RankGroup() = default;
  virtual int rank() const = 0;
  virtual int world_size() const = 0;
  virtual bool is_root() const = 0;
  // nn::ProcessGroup::GatherToRoot: every rank's `mine`, in rank order, on rank 0.
  virtual util::Result<std::vector<std::string>> GatherToRoot(const std::string& mine, const std::string& phase) = 0;
};

// The library's entry points. Each runs a command, or one torch step of one, in the calling
// process; exit codes as commands.h.
struct TorchCommands {
  int (*train)(const TrainArgs& args);
  int (*weights_import)(const WeightsImportArgs& args);
  nn::TorchRuntimeInfo (*query_runtime)();                     // nn::QueryTorchRuntime
  double (*measure_matmul_gflops)(int n);                      // nn::MeasureMatmulGflops
  // nn::ResolveDistributed with std::getenv.
  util::Result<std::optional<nn::DistributedOptions>> (*resolve_distributed)(const nn::DistributedFlags& flags);
  // nn::ProcessGroup::Create.
  util::Result<std::unique_ptr<RankGroup>> (*join_group)(const nn::DistributedOptions& options);
};

// Bumped whenever TorchCommands, the argument structs or the executable functions the library
// calls change; the executable refuses a library of another version.
inline constexpr int kTorchCommandsAbiVersion = 1;

// The library, opened on first use: nn::ConfigureTorchRuntime() (threads, allocator) has run and
// nn::ComponentRegistry() is Plugins().registry. nullptr in a build without LibTorch or when the
// library cannot be opened; `*error` then says why ("this posevote was built without LibTorch",
// or the path and dlerror()).
const TorchCommands* LoadTorchCommands(std::string* error);

// Whether `flags` or the environment (WORLD_SIZE) can ask to join a process group. When not,
// nn::ResolveDistributed would say "run alone" (nn/distributed.h), so eval loads no library.
bool MayJoinProcessGroup(const nn::DistributedFlags& flags);

// LoadTorchCommands for `command` ("train", "weights import", ...): on failure prints
// "error: COMMAND: ..." to stderr and returns nullptr; the command then exits 2 (kExitUsage).
const TorchCommands* TorchCommandsOrReport(const std::string& command);

}  // namespace posevote::apps

// The library's one C entry point (looked up with dlsym): fills nothing and returns nullptr when
// `abi_version` is not the library's kTorchCommandsAbiVersion. `registry` becomes
// nn::ComponentRegistry(); `*abi_out` is set to the library's version either way.
extern "C" const posevote::apps::TorchCommands* posevote_cli_torch_commands(int abi_version,
                                                                            const posevote::plugin::Registry* registry,
                                                                            int* abi_out);
