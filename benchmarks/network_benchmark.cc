// Forward time of nn::Network per stage and in total, for configs/dftr-tiny.yaml and
// configs/dftr.yaml, and the same for configs/ffb6d(-tiny).yaml and configs/pvn3d(-tiny).yaml
// (random weights: the time does not depend on them), eval mode, inference mode, on one seeded
// synthetic frame preprocessed by the config's own pipeline. Counters: per-stage milliseconds
// (mean over the iterations), min_ms (the fastest forward: on the shared machine the closest to
// its own speed; the Time column is the mean), parameters, and the process's peak resident memory
// (VmHWM, MiB) after the run; run each full config alone to read its peak:
//   build/bin/network_benchmark --benchmark_filter=tiny        (all three tiny configs)
//   build/bin/network_benchmark --benchmark_filter=ffb6d_full  (pvn3d_full; 'BM_Forward/full/' for DFTr alone)
// ffb6d_small and dftr_small: configs/ffb6d.yaml and configs/dftr-released.yaml (released widths) at
// 120×160 / 2 048 points:  build/bin/network_benchmark --benchmark_filter='BM_Forward/(ffb6d|dftr)_small/'
// POSEVOTE_TORCH_PROFILE=PREFIX writes a torch profiler trace of each run's timed forwards
// (scripts/torch_profile.py sums it per operator and stage; docs/benchmarks.md, "Where the time goes").
// Every config also runs as NAME_bf16: the forward under nn::ScopedBf16Autocast, as
// predictor/learned's `precision: bf16` runs it (skipped on a CPU without AVX-512 BF16).
// Threads: nn::ConfigureTorchRuntime as predictor/learned uses it (OpenBLAS on all hardware
// threads, torch intra-op 1).
#include <benchmark/benchmark.h>
#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "posevote/nn/input.h"
#include "posevote/nn/network.h"
#include "posevote/nn/runtime.h"
#include "posevote/pipeline/config.h"
#include "posevote/pipeline/pipeline.h"
#include "posevote/synth/scene.h"
#include "posevote/plugin/loader.h"
#include "posevote/util/strings.h"

namespace posevote {
namespace {

struct Plugins {
  plugin::Loader loader;
  plugin::Registry registry;
};
Plugins& GetPlugins() {
  static Plugins* p = [] {
    auto* plugins = new Plugins();
    (void)plugins->loader.LoadFolders({POSEVOTE_BUILD_PLUGIN_DIR}, plugins->registry);
    return plugins;
  }();
  return *p;
}

double PeakRssMiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // kB
  }
  return 0.0;
}

// The released networks at the small frame size (120×160 image, 2 048 points) with their full
// widths and heads: the sizes of the reference-PyTorch comparison of docs/benchmarks.md.
const std::vector<std::string> kSmallFrame = {
    "preprocess.num_points=2048", "predictor.params.num_points=2048", "predictor.params.image_height=120",
    "predictor.params.image_width=160"};

void BM_Forward(benchmark::State& state, const std::string& config_name, bool bf16,
                const std::vector<std::string>& overrides = {}) {
  if (const std::string why = bf16 ? nn::Bf16Unavailable() : ""; !why.empty()) return state.SkipWithError(why.c_str());
  const int blas_threads = nn::ConfigureTorchRuntime(0);
  util::Diagnostics diagnostics;
  auto loaded = pipeline::LoadPipelineConfig(std::string(POSEVOTE_SOURCE_DIR) + "/configs/" + config_name, overrides,
                                             GetPlugins().loader, GetPlugins().registry, diagnostics);
  if (!loaded) return state.SkipWithError(diagnostics.ToString().c_str());
  auto config = nn::NetworkConfigFromParams(loaded->options.predictor.params);
  if (!config.ok()) return state.SkipWithError(config.status().message().c_str());
  auto net = nn::Network::Create(*config, GetPlugins().registry, 0);
  if (!net.ok()) return state.SkipWithError(net.status().message().c_str());
  (*net)->eval();

  // One synthetic frame at the network's size, preprocessed like the pipeline does.
  const synth::SyntheticSceneOptions scene = synth::SceneOptionsForImage(config->image_width, config->image_height);
  auto frame = synth::RenderSyntheticFrame(synth::MakeSyntheticObjects(3).value(), scene, 1);
  if (!frame.ok()) return state.SkipWithError(frame.status().message().c_str());
  // The config's preprocessing, composed with the oracle (so that no second network is built).
  pipeline::PipelineOptions preprocess_only = loaded->options;
  preprocess_only.predictor = {"predictor/oracle", config::ConfigNode::Map(), {}, {}};
  util::Diagnostics compose_diagnostics;
  auto composed = pipeline::Pipeline::Compose(preprocess_only, GetPlugins().registry, compose_diagnostics);
  if (!composed) return state.SkipWithError(compose_diagnostics.ToString().c_str());
  auto observation = composed->Preprocess(*frame);
  if (!observation.ok()) return state.SkipWithError(observation.status().message().c_str());
  auto input = nn::BuildNetworkInput(*observation, frame->rgb);
  if (!input.ok()) return state.SkipWithError(input.status().message().c_str());

  std::map<std::string, double> stage_ms;
  std::vector<std::string> order;
  // POSEVOTE_STAGE_PEAK=1: the process's peak resident memory after each stage of the warm-up
  // forward (counters hwm_<stage>_MiB), which shows the stage that sets the peak.
  bool stage_peak = util::EnvironmentSwitch("POSEVOTE_STAGE_PEAK");
  std::map<std::string, double> stage_hwm;
  (*net)->set_timing_hook([&](const std::string& stage, double ms) {
    if (!stage_ms.count(stage)) order.push_back(stage);
    stage_ms[stage] += ms;
    if (stage_peak) stage_hwm[stage] = PeakRssMiB();
  });
  // Inference mode: no autograd bookkeeping at all (predictor/learned's NoGradGuard takes the same
  // eval paths, e.g. the head's fused one).
  c10::InferenceMode inference;
  const nn::ScopedBf16Autocast autocast(bf16);  // precision: bf16 of predictor/learned
  {
    auto warm = (*net)->Forward(*input);  // warm-up (allocator, thread pool), not timed
    if (!warm.ok()) return state.SkipWithError(warm.status().message().c_str());
    benchmark::DoNotOptimize(warm->offsets.data_ptr());
  }
  stage_ms.clear();
  stage_peak = false;  // the warm-up's figures stand
  // POSEVOTE_TORCH_PROFILE=PREFIX: the timed forwards under torch's (legacy) profiler, written as a
  // Chrome trace to PREFIX<config>[_bf16].json; scripts/torch_profile.py sums it per operator
  // and stage (the profiler's own cost inflates the times a little).
  std::optional<torch::autograd::profiler::RecordProfile> profile;
  if (const char* prefix = std::getenv("POSEVOTE_TORCH_PROFILE"); prefix != nullptr && *prefix != '\0') {
    std::string name = config_name.substr(0, config_name.rfind('.')) + (overrides.empty() ? "" : "_small");
    profile.emplace(std::string(prefix) + name + (bf16 ? "_bf16" : "") + ".json");
  }
  double fastest_ms = std::numeric_limits<double>::infinity();
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    auto out = (*net)->Forward(*input);
    benchmark::DoNotOptimize(out->offsets.data_ptr());
    const std::chrono::duration<double, std::milli> elapsed = std::chrono::steady_clock::now() - start;
    fastest_ms = std::min(fastest_ms, elapsed.count());
  }
  profile.reset();  // writes the trace
  for (const std::string& stage : order) {
    state.counters[stage + "_ms"] = stage_ms[stage] / static_cast<double>(state.iterations());
  }
  state.counters["min_ms"] = fastest_ms;  // the fastest forward: the closest to the machine's own speed
  state.counters["params_M"] = static_cast<double>((*net)->num_parameters()) / 1e6;
  state.counters["peak_rss_MiB"] = PeakRssMiB();
  for (const auto& [stage, mib] : stage_hwm) state.counters["hwm_" + stage + "_MiB"] = mib;
  state.counters["blas_threads"] = blas_threads;
  state.counters["torch_threads"] = at::get_num_threads();
}

BENCHMARK_CAPTURE(BM_Forward, tiny, std::string("dftr-tiny.yaml"), false)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, tiny_bf16, std::string("dftr-tiny.yaml"), true)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, full, std::string("dftr.yaml"), false)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK_CAPTURE(BM_Forward, full_bf16, std::string("dftr.yaml"), true)->Unit(benchmark::kMillisecond)->Iterations(2);
// [FFB6D] and [PVN3D] (issue 6): the same forward for the three-network table of docs/benchmarks.md.
BENCHMARK_CAPTURE(BM_Forward, ffb6d_tiny, std::string("ffb6d-tiny.yaml"), false)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, ffb6d_tiny_bf16, std::string("ffb6d-tiny.yaml"), true)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, ffb6d_full, std::string("ffb6d.yaml"), false)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK_CAPTURE(BM_Forward, ffb6d_full_bf16, std::string("ffb6d.yaml"), true)->Unit(benchmark::kMillisecond)->Iterations(2);
// FFB6D and DFTr (released variant) with the released widths at 120×160 / 2 048 points.
BENCHMARK_CAPTURE(BM_Forward, ffb6d_small, std::string("ffb6d.yaml"), false, kSmallFrame)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, ffb6d_small_bf16, std::string("ffb6d.yaml"), true, kSmallFrame)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, dftr_small, std::string("dftr-released.yaml"), false, kSmallFrame)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, dftr_small_bf16, std::string("dftr-released.yaml"), true, kSmallFrame)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, pvn3d_tiny, std::string("pvn3d-tiny.yaml"), false)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, pvn3d_tiny_bf16, std::string("pvn3d-tiny.yaml"), true)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Forward, pvn3d_full, std::string("pvn3d.yaml"), false)->Unit(benchmark::kMillisecond)->Iterations(2);
BENCHMARK_CAPTURE(BM_Forward, pvn3d_full_bf16, std::string("pvn3d.yaml"), true)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace
}  // namespace posevote
