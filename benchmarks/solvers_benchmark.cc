// Benchmarks of the solvers family (solver/kabsch, refiner/ceres, refiner/icp): one body per
// interface, BENCHMARK_CAPTURE per plugin key, problem sizes as arguments.
//   build/bin/solvers_benchmark --benchmark_min_time=0.2
// Targets on the 2-core build machine: Kabsch on 9 fields ≤ 5 µs; Ceres keypoints only ≤ 1 ms;
// Ceres with 2000 point-to-plane residuals and 3 outer iterations ≤ 20 ms. ICP is for reference.
// Scenes are the tests' synthetic ones (tests/solvers/synthetic.h), seeded.
#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <utility>
#include <vector>

#include "../tests/solvers/synthetic.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/check.h"
#include "solvers/kabsch.h"
#include "solvers/register.h"

namespace posevote::solvers {
namespace {

using testing::kDegree;

const plugin::Registry& SolverRegistry() {
  static const plugin::Registry registry = [] {
    plugin::Registry r;
    PV_CHECK(RegisterSolverPlugins(r).ok());
    return r;
  }();
  return registry;
}

// The plugin's defaults with `overrides` (name, YAML scalar text) applied.
template <typename Interface>
std::unique_ptr<Interface> Create(const std::string& key,
                                  const std::vector<std::pair<std::string, std::string>>& overrides) {
  const plugin::PluginInfo* info = SolverRegistry().Find(key);
  PV_CHECK(info != nullptr);
  config::ConfigNode params = config::ConfigNode::Map();
  for (const config::ParamSpec& spec : info->schema->specs()) params.Set(spec.name, spec.default_value);
  for (const auto& [name, value] : overrides) params.Set(name, config::ConfigNode::Scalar(value));
  auto created = SolverRegistry().Create<Interface>(key, params);
  PV_CHECK_MSG(created.ok(), created.status().ToString());
  return std::move(created).value();
}

// A 0.12 × 0.08 × 0.05 m box (4 mm cells, 2400 vertices) seen obliquely, 9 fields (8
// keypoints + center) voted with 2 mm noise, 3000 visible surface points, and an initial
// pose 2° and 5 mm off the Kabsch fit to those keypoints (from the fit itself a keypoint-only
// refinement would have nothing to do).
struct Scene : testing::BoxScene {
  geometry::Rigid3d initial;
};

Scene MakeScene(int num_fields) {
  std::mt19937 rng(7);
  Scene s{testing::MakeBoxScene(0.004f, num_fields - 1, /*oblique=*/true, 3000, rng), {}};
  testing::AddNoise(s.keypoints, 0.002, rng);
  auto fit = FitRigid(s.fields, s.keypoints.positions, Eigen::VectorXd::Ones(num_fields));
  PV_CHECK(fit.ok());
  s.initial = testing::Perturb(*fit, 2 * kDegree, 0.005, rng);
  return s;
}

// Solver: range(0) fields.
void BM_Solve(benchmark::State& state, const std::string& key) {
  const Scene s = MakeScene(static_cast<int>(state.range(0)));
  const auto solver = Create<pipeline::PoseSolver>(key, {});
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop idiom
    auto pose = solver->Solve(s.fields, s.keypoints);
    PV_CHECK(pose.ok());
    benchmark::DoNotOptimize(pose);
  }
  state.counters["fields"] = static_cast<double>(s.fields.rows());
}
BENCHMARK_CAPTURE(BM_Solve, solver_kabsch, std::string("solver/kabsch"))->Arg(9)->Arg(100);

// Refiner: range(0) observed points (0 = keypoints only, Ceres), `overrides` fixed params.
void BM_Refine(benchmark::State& state, const std::string& key,
               const std::vector<std::pair<std::string, std::string>>& overrides) {
  const int points = static_cast<int>(state.range(0));
  const Scene s = MakeScene(9);
  auto params = overrides;
  params.emplace_back("max_points", std::to_string(points));
  if (key == "refiner/ceres") params.emplace_back("point_to_plane", points > 0 ? "true" : "false");
  const auto refiner = Create<pipeline::PoseRefiner>(key, params);
  pipeline::RefineInput input;
  input.cam_from_obj = s.initial;
  input.model_points = &s.fields;
  input.keypoints = &s.keypoints;
  input.votes = &s.votes;
  input.model = &s.model;
  int iterations = 0;
  double error_m = 0;
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): Google Benchmark's loop idiom
    auto refined = refiner->Refine(input);
    PV_CHECK_MSG(refined.ok(), refined.status().ToString());
    iterations = refined->iterations;
    error_m = testing::TranslationError(refined->cam_from_obj, s.truth);
    benchmark::DoNotOptimize(refined);
  }
  state.counters["fields"] = static_cast<double>(s.fields.rows());
  state.counters["points"] = points;
  state.counters["model_points"] = static_cast<double>(s.model.vertices.rows());
  state.counters["iterations"] = iterations;
  state.counters["error_mm"] = 1e3 * error_m;
}
BENCHMARK_CAPTURE(BM_Refine, refiner_ceres, std::string("refiner/ceres"),
                  std::vector<std::pair<std::string, std::string>>{})
    ->Arg(0)
    ->Arg(500)
    ->Arg(2000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Refine, refiner_icp_point_to_point, std::string("refiner/icp"),
                  std::vector<std::pair<std::string, std::string>>{{"method", "point_to_point"}})
    ->Arg(500)
    ->Arg(2000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Refine, refiner_icp_point_to_plane, std::string("refiner/icp"),
                  std::vector<std::pair<std::string, std::string>>{{"method", "point_to_plane"}})
    ->Arg(500)
    ->Arg(2000)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace posevote::solvers
