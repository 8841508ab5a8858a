// Benchmarks of the fusion/dftr block (wrapper included) at the paper's stage sizes (docs/references.md §1.3):
//   ds3: RGB 1024@60×80 + points 512@50, D = 2048 (4 850 tokens)
//   up0: RGB 256@120×160 + points 256@200, D = 512 (19 400 tokens)
// Batch 1, eval mode, NoGradGuard, random features, torch on all hardware threads
// (nn::ConfigureTorchRuntime). Arguments: stage (0 = ds3, 1 = up0) and attention_chunk (query rows
// per self-attention chunk; 0 = unchunked, which materialises the B×h×T×T score matrix).
//
// Counters: peak_rss_MB = VmHWM of the process after the timed forwards, with the high-water mark
// reset (/proc/self/clear_refs ← 5) right after the block was built and bound, so it covers the
// weights plus the forward's activations and scratch; weights_MB = the block's parameters and
// buffers; rss_before_MB = VmRSS just before the forwards (libraries, weights, inputs), so
// peak_rss_MB − rss_before_MB is what the forward itself adds; params_M = its parameter count.
//
//   build/bin/fusion_benchmark --benchmark_filter='BM_DftrForward/0/1024|BM_DftrForward/1/1024'
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <fstream>
#include <string>

#include "fusion/dftr.h"
#include "posevote/nn/runtime.h"
#include "posevote/util/check.h"

namespace posevote::fusion {
namespace {

// A field of /proc/self/status in kB ("VmHWM", "VmRSS"), or -1.
long ProcStatusKb(const std::string& field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stol(line.substr(field.size() + 1));
  }
  return -1;
}

// Resets VmHWM to the current RSS (Linux >= 4.0); false where the kernel refuses.
bool ResetPeakRss() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
  return static_cast<bool>(clear);
}

void BM_DftrForward(benchmark::State& state) {
  static const int threads = nn::ConfigureTorchRuntime();
  const bool up0 = state.range(0) == 1;
  nn::StageShape stage;
  stage.stage = up0 ? "up0" : "ds3";
  stage.image_channels = up0 ? 256 : 1024;
  stage.image_height = up0 ? 120 : 60;
  stage.image_width = up0 ? 160 : 80;
  stage.point_channels = up0 ? 256 : 512;
  stage.num_points = up0 ? 200 : 50;
  DftrOptions options;
  options.dim = up0 ? 512 : 2048;
  options.attention_chunk = static_cast<int>(state.range(1));
  torch::manual_seed(0);
  const auto block_owner = DftrFusion::Create(options).value();
  DftrFusion& block = *block_owner;
  PV_CHECK(block.Bind(stage).ok());
  block.module()->eval();
  torch::NoGradGuard no_grad;
  const at::Tensor image = torch::randn({1, stage.image_channels, stage.image_height, stage.image_width});
  const at::Tensor points = torch::randn({1, stage.point_channels, stage.num_points});
  double weight_bytes = 0.0, params = 0.0;
  for (const auto& p : block.module()->parameters()) {
    weight_bytes += static_cast<double>(p.numel() * p.element_size());
    params += static_cast<double>(p.numel());
  }
  for (const auto& b : block.module()->buffers()) weight_bytes += static_cast<double>(b.numel() * b.element_size());
  const double rss_before_mb = static_cast<double>(ProcStatusKb("VmRSS")) / 1024.0;
  const bool reset = ResetPeakRss();
  for (auto _ : state) {
    auto fused = block.Fuse(image, points, nn::NetworkInput{});
    benchmark::DoNotOptimize(fused->first.data_ptr());
  }
  state.counters["peak_rss_MB"] = reset ? static_cast<double>(ProcStatusKb("VmHWM")) / 1024.0 : -1.0;
  state.counters["rss_before_MB"] = rss_before_mb;
  state.counters["weights_MB"] = weight_bytes / (1024.0 * 1024.0);
  state.counters["params_M"] = params / 1e6;
  state.counters["tokens"] = static_cast<double>(stage.image_height * stage.image_width + stage.num_points);
  state.counters["threads"] = threads;
}

// The full-size forwards take seconds each: one timed iteration per configuration.
BENCHMARK(BM_DftrForward)
    ->ArgNames({"stage", "chunk"})
    ->Args({0, 1024})
    ->Args({1, 1024})
    ->Args({1, 4096})
    ->Args({1, 0})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace
}  // namespace posevote::fusion
