// Benchmarks of the config module's YAML parser (config::ParseYamlString: yaml-cpp's event stream
// built into ConfigNode with marks and the duplicate-key check) on large documents: one block map
// of N keys, one with a duplicate of the first key as its last line (the error path), and a flow
// sequence of N scalars. Sizes as arguments; counters give the keys and bytes per second.
//
//   build/bin/config_benchmark --benchmark_filter='BlockMap/1000000'
#include <benchmark/benchmark.h>

#include <string>

#include "posevote/config/node.h"
#include "posevote/util/check.h"
#include "posevote/util/diagnostics.h"

namespace posevote::config {
namespace {

// "key_0: 0\nkey_1: 1\n..." with `num_keys` distinct keys.
std::string BlockMapText(int num_keys) {
  std::string text;
  text.reserve(static_cast<std::size_t>(num_keys) * 20);
  for (int i = 0; i < num_keys; ++i) text += "key_" + std::to_string(i) + ": " + std::to_string(i) + "\n";
  return text;
}

void SetCounters(benchmark::State& state, std::size_t bytes) {
  state.counters["keys"] = static_cast<double>(state.range(0));
  state.counters["keys_per_s"] =
      benchmark::Counter(static_cast<double>(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes));
}

void BM_ParseYamlBlockMap(benchmark::State& state) {
  const std::string text = BlockMapText(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    util::Diagnostics diagnostics;
    std::optional<ConfigNode> root = ParseYamlString(text, "bench.yaml", diagnostics);
    PV_CHECK(root && root->entries().size() == static_cast<std::size_t>(state.range(0)));
    benchmark::DoNotOptimize(root);
  }
  SetCounters(state, text.size());
}
BENCHMARK(BM_ParseYamlBlockMap)->Arg(1000)->Arg(10000)->Arg(160000)->Arg(1000000)->Unit(benchmark::kMillisecond);

// The last line repeats the first key: the whole map is built, then refused with both positions.
void BM_ParseYamlBlockMapDuplicateLast(benchmark::State& state) {
  const std::string text = BlockMapText(static_cast<int>(state.range(0))) + "key_0: again\n";
  for (auto _ : state) {
    util::Diagnostics diagnostics;
    std::optional<ConfigNode> root = ParseYamlString(text, "bench.yaml", diagnostics);
    PV_CHECK(!root && diagnostics.num_errors() == 1);
    benchmark::DoNotOptimize(root);
  }
  SetCounters(state, text.size());
}
BENCHMARK(BM_ParseYamlBlockMapDuplicateLast)->Arg(1000)->Arg(1000000)->Unit(benchmark::kMillisecond);

void BM_ParseYamlFlowSequence(benchmark::State& state) {
  std::string text = "[";
  for (int i = 0; i < state.range(0); ++i) text += (i == 0 ? "" : ", ") + std::to_string(i);
  text += "]\n";
  for (auto _ : state) {
    util::Diagnostics diagnostics;
    std::optional<ConfigNode> root = ParseYamlString(text, "bench.yaml", diagnostics);
    PV_CHECK(root && root->items().size() == static_cast<std::size_t>(state.range(0)));
    benchmark::DoNotOptimize(root);
  }
  SetCounters(state, text.size());
}
BENCHMARK(BM_ParseYamlFlowSequence)->Arg(1000)->Arg(1000000)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace posevote::config
