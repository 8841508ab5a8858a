// Benchmarks of the voter plugins (kind "voter"): one body for the Voter interface, one
// BENCHMARK_CAPTURE per plugin key and configuration, the number of votes M as the argument.
//
// Input: one synthetic object (voting/synthetic_votes.h) with F = 9 fields (8 keypoints and the
// center), M points in a 0.2 m box, 5° angular noise, 10 % outlier directions and confidences;
// the same input for every voter. Times are per object (all 9 fields). An optional second
// argument `simd` caps the instruction set of the hand-vectorised loops (posevote/util/cpu.h:
// 0 baseline, 1 AVX2+FMA, 2 AVX-512; default the best the CPU has). MeanShift runs on all
// hardware threads (its default), so compare its wall ("Time") column. BM_VoterFile times
// voter/wvwv on the votes of an .npz instead (POSEVOTE_VOTES_NPZ; see below).
//
//   build/bin/voting_benchmark --benchmark_min_time=0.2
#include <benchmark/benchmark.h>

#include <cctype>
#include <cstdlib>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "posevote/config/node.h"
#include "posevote/io/npy.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"
#include "posevote/util/cpu.h"
#include "voting/register.h"
#include "voting/synthetic_votes.h"

namespace posevote::voting {

using util::ActiveSimdLevel;
using util::LimitSimdLevel;
using util::SimdLevel;
namespace {

constexpr int kFields = 9;

const plugin::Registry& VotingRegistry() {
  static const plugin::Registry* registry = [] {
    auto* r = new plugin::Registry();
    PV_CHECK(RegisterVotingPlugins(*r).ok());
    return r;
  }();
  return *registry;
}

// The defaults of `key` with "a.b=value" overrides (a quoted scalar where the value is a word).
config::ConfigNode Params(const std::string& key, const std::vector<std::pair<std::string, std::string>>& overrides) {
  const plugin::PluginInfo* info = VotingRegistry().Find(key);
  PV_CHECK(info != nullptr);
  config::ConfigNode params = config::ConfigNode::Map();
  for (const config::ParamSpec& spec : info->schema->specs()) params.Set(spec.name, spec.default_value);
  for (const auto& [path, value] : overrides) {
    const std::vector<std::string> parts = util::Split(path, '.');
    config::ConfigNode* node = &params;
    for (size_t k = 0; k + 1 < parts.size(); ++k) node = node->FindMutable(parts[k]);
    PV_CHECK(node != nullptr);
    const bool word = !value.empty() && std::isalpha(static_cast<unsigned char>(value[0]));
    node->Set(parts.back(), config::ConfigNode::Scalar(value, {}, word));
  }
  return params;
}

// The timed loop over one input.
void RunVoter(benchmark::State& state, const std::string& key,
              const std::vector<std::pair<std::string, std::string>>& overrides, const pipeline::VoteInput& input) {
  auto voter = VotingRegistry().Create<pipeline::Voter>(key, Params(key, overrides));
  PV_CHECK_MSG(voter.ok(), voter.status().ToString());
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): the benchmark loop idiom
    auto keypoints = (*voter)->Vote(input);
    PV_CHECK_MSG(keypoints.ok(), keypoints.status().ToString());
    benchmark::DoNotOptimize(keypoints->positions.data());
  }
  state.counters["M"] = static_cast<double>(input.num_points());
  state.counters["fields"] = input.num_fields();
  state.counters["simd"] = static_cast<double>(ActiveSimdLevel());
  state.counters["votes/s"] = benchmark::Counter(static_cast<double>(input.num_points()) * input.num_fields(),
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Voter(benchmark::State& state, const std::string& key,
              const std::vector<std::pair<std::string, std::string>>& overrides) {
  LimitSimdLevel(state.range(1) >= 0 ? static_cast<SimdLevel>(state.range(1)) : SimdLevel::kAvx512);
  SyntheticVoteOptions options;
  options.num_points = static_cast<int>(state.range(0));
  options.num_fields = kFields;
  options.angular_noise_deg = 5.0;
  options.outlier_fraction = 0.1;
  options.with_confidences = true;
  options.seed = 7;
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  RunVoter(state, key, overrides, votes.input);
  LimitSimdLevel(SimdLevel::kAvx512);
}

// BM_VoterFile/wvwv_top80, /wvwv_all: the votes of the .npz that POSEVOTE_VOTES_NPZ names
// (points (M, 3), offsets (F, M, 3), confidences (F, M), as numpy.savez writes them), with the
// default instruction set. benchmarks/python_binding_benchmark.py writes there the votes it gives
// posevote.vote, so that the binding's overhead is timed on the same input. Registered only when
// the variable is set.
pipeline::VoteInput VotesFromNpz(const std::string& path) {
  auto npz = io::ReadNpz(path);
  PV_CHECK_MSG(npz.ok(), npz.status().ToString());
  const io::NpyArray* points = npz->Find("points");
  const io::NpyArray* offsets = npz->Find("offsets");
  const io::NpyArray* confidences = npz->Find("confidences");
  PV_CHECK_MSG(points && offsets && confidences && points->shape.size() == 2 && offsets->shape.size() == 3 &&
                   confidences->shape.size() == 2,
               path << ": expected points (M, 3), offsets (F, M, 3), confidences (F, M)");
  const Eigen::Index m = points->shape[0], fields = offsets->shape[0];
  PV_CHECK_MSG(points->shape[1] == 3 && offsets->shape[1] == m && offsets->shape[2] == 3 &&
                   confidences->shape[0] == fields && confidences->shape[1] == m,
               path << ": the shapes do not agree");
  pipeline::VoteInput input;
  input.obj_id = 1;
  input.points.resize(m, 3);
  for (Eigen::Index i = 0; i < m * 3; ++i) input.points.data()[i] = static_cast<float>(points->Real(i));
  for (Eigen::Index f = 0; f < fields; ++f) {
    Points3f o(m, 3);
    for (Eigen::Index i = 0; i < m * 3; ++i) o.data()[i] = static_cast<float>(offsets->Real(f * m * 3 + i));
    input.offsets.push_back(std::move(o));
    Eigen::VectorXf w(m);
    for (Eigen::Index i = 0; i < m; ++i) w[i] = static_cast<float>(confidences->Real(f * m + i));
    input.weights.push_back(std::move(w));
  }
  return input;
}

[[maybe_unused]] const bool kFileBenchmarks = [] {
  const char* path = std::getenv("POSEVOTE_VOTES_NPZ");
  if (path == nullptr || *path == '\0') return false;
  static const pipeline::VoteInput input = VotesFromNpz(path);
  using Overrides = std::vector<std::pair<std::string, std::string>>;
  for (const auto& [name, overrides] : {std::pair{"wvwv_top80", Overrides{}}, std::pair{"wvwv_all", Overrides{{"top_k", "0"}}}}) {
    benchmark::RegisterBenchmark((std::string("BM_VoterFile/") + name).c_str(),
                                 [overrides = overrides](benchmark::State& state) {
                                   RunVoter(state, "voter/wvwv", overrides, input);
                                 })
        ->Unit(benchmark::kMicrosecond);
  }
  return true;
}();

// M ∈ sizes, with the default instruction set.
void Sizes(benchmark::internal::Benchmark* b, std::initializer_list<int> sizes) {
  for (int m : sizes) b->Args({m, -1});
  b->ArgNames({"M", "simd"});
}

BENCHMARK_CAPTURE(BM_Voter, wvwv_all, std::string("voter/wvwv"), {{"top_k", "0"}})
    ->ArgsProduct({{2000, 12800}, {2, 1, 0}})
    ->ArgNames({"M", "simd"})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Voter, wvwv_top80, std::string("voter/wvwv"), {})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {2000, 12800});
    })
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Voter, wvwv_cauchy_all, std::string("voter/wvwv"), {{"top_k", "0"}, {"robust.loss", "cauchy"}})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {2000, 12800});
    })
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Voter, wvwv_top80_cauchy, std::string("voter/wvwv"), {{"robust.loss", "cauchy"}})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {2000, 12800});
    })
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Voter, wvwv_huber_all, std::string("voter/wvwv"), {{"top_k", "0"}, {"robust.loss", "huber"}})
    ->Apply([](benchmark::internal::Benchmark* b) { Sizes(b, {2000}); })
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Voter, meanshift_blurring, std::string("voter/meanshift"), {})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {500, 2000});
    })
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Voter, meanshift_classic_h008, std::string("voter/meanshift"),
                  {{"variant", "classic"}, {"bandwidth_m", "0.08"}})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {500, 2000});
    })
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Voter, ransac, std::string("voter/ransac"), {})
    ->Apply([](benchmark::internal::Benchmark* b) {
      Sizes(b, {2000, 12800});
    })
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace posevote::voting
