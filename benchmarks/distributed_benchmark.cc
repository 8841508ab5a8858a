// The gradient all-reduce of data-parallel training (nn::ProcessGroup::AllReduceMeanGradients:
// flatten into 25 MiB buckets, Gloo all-reduce over 127.0.0.1, average, copy back) between two
// processes, for the parameter counts of configs/dftr-tiny.yaml (3 137 668) and configs/dftr.yaml
// (138.65 M), as float gradients in tensors of the networks' typical sizes. Counters: bytes per
// step and rank, buckets.
//   build-dist/bin/distributed_benchmark
// The binary is both ranks: rank 0 (the one run) spawns itself as rank 1 with PV_BENCH_RANK=1;
// both run the same benchmarks with fixed iteration counts, so their collectives pair up.
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "posevote/nn/distributed.h"

extern char** environ;

namespace posevote {
namespace {

struct Pair {
  std::unique_ptr<nn::ProcessGroup> group;
  pid_t partner = -1;
  ~Pair() {
    group.reset();
    if (partner > 0) ::waitpid(partner, nullptr, 0);
  }
};

nn::ProcessGroup& Group() {
  static Pair p;
  if (p.group == nullptr) {
    const char* rank_env = std::getenv("PV_BENCH_RANK");
    const int rank = rank_env == nullptr ? 0 : std::atoi(rank_env);
    int port = rank == 0 ? nn::FreeLoopbackPort() : std::atoi(std::getenv("PV_BENCH_PORT"));
    if (rank == 0) {
      std::vector<std::string> env;
      for (char** e = environ; *e != nullptr; ++e) env.emplace_back(*e);
      env.push_back("PV_BENCH_RANK=1");
      env.push_back("PV_BENCH_PORT=" + std::to_string(port));
      std::vector<char*> envp;
      for (std::string& s : env) envp.push_back(s.data());
      envp.push_back(nullptr);
      // The same arguments (a --benchmark_filter must select the same benchmarks on both).
      std::vector<std::string> args;
      {
        std::ifstream cmdline("/proc/self/cmdline", std::ios::binary);
        for (std::string a; std::getline(cmdline, a, '\0');) args.push_back(a);
      }
      std::string exe = std::filesystem::read_symlink("/proc/self/exe").string();
      std::vector<char*> argv = {exe.data()};
      for (std::size_t i = 1; i < args.size(); ++i) argv.push_back(args[i].data());
      argv.push_back(nullptr);
      posix_spawn_file_actions_t actions;
      posix_spawn_file_actions_init(&actions);
      posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);  // rank 1's table
      posix_spawn(&p.partner, exe.c_str(), &actions, nullptr, argv.data(), envp.data());
      posix_spawn_file_actions_destroy(&actions);
    }
    nn::DistributedOptions o;
    o.host = "127.0.0.1";
    o.port = port;
    o.world_size = 2;
    o.rank = rank;
    o.timeout = std::chrono::seconds(120);
    auto group = nn::ProcessGroup::Create(o);
    if (!group.ok()) {
      std::fprintf(stderr, "%s\n", group.status().message().c_str());
      std::exit(1);
    }
    p.group = std::move(group).value();
  }
  return *p.group;
}

// `total` parameters as tensors of at most 2.4 M elements (a 3×3 conv of 512×512 channels),
// each with a gradient.
std::vector<at::Tensor> Parameters(std::int64_t total) {
  std::vector<at::Tensor> params;
  for (std::int64_t left = total; left > 0;) {
    const std::int64_t n = std::min<std::int64_t>(left, 512 * 512 * 9);
    at::Tensor p = torch::zeros({n});
    p.mutable_grad() = torch::full({n}, 1.0f + static_cast<float>(params.size() % 7));
    params.push_back(p);
    left -= n;
  }
  return params;
}

void BM_AllReduceMeanGradients(benchmark::State& state) {
  nn::ProcessGroup& group = Group();
  const std::vector<at::Tensor> params = Parameters(state.range(0));
  for (auto _ : state) {
    const util::Status st = group.AllReduceMeanGradients(params, "benchmark");
    if (!st.ok()) {
      state.SkipWithError(st.message().c_str());
      break;
    }
  }
  state.counters["bytes"] = static_cast<double>(group.gradient_stats().bytes);
  state.counters["buckets"] = group.gradient_stats().buckets;
  state.counters["parameters"] = static_cast<double>(state.range(0));
  state.counters["MB_per_s"] = benchmark::Counter(static_cast<double>(group.gradient_stats().bytes) / 1e6,
                                                  benchmark::Counter::kIsIterationInvariantRate);
}
// Fixed iteration counts: both ranks run exactly these collectives.
BENCHMARK(BM_AllReduceMeanGradients)->Name("BM_AllReduceMeanGradients/tiny")->Arg(3137668)->Iterations(30)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_AllReduceMeanGradients)->Name("BM_AllReduceMeanGradients/full")->Arg(138650000)->Iterations(5)
    ->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace posevote
