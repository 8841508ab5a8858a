// Pose-error timings (eval/metrics.h, eval/bop_errors.h) on a 2 600-point model, the size of a
// YCB-Video points.xyz: ADD-S with the k-d tree (one call with the cached tree, a prebuilt
// AddSIndex, a tree built for the call) against brute force, VSD per pose at 640×480,
// MSSD and MSPD per pose over 1 (no symmetry), 4 (discrete) and 630 (continuous + flip)
// symmetry transforms.
// Run: build/bin/eval_benchmark
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <numbers>
#include <vector>

#include "posevote/eval/bop_errors.h"
#include "posevote/eval/metrics.h"
#include "posevote/geometry/mesh.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

namespace posevote {
namespace {

constexpr int kModelPoints = 2600;

geometry::CameraIntrinsics YcbCamera() { return {1066.778, 1067.487, 312.9869, 241.3109, 640, 480}; }

const geometry::TriangleMesh& Mesh() {
  static const geometry::TriangleMesh mesh = synth::MakeBoxWithHandle(0.1, 0.07, 0.05, 0.03, 0.02, 0.02, 0.005);
  return mesh;
}

const Points3f& ModelPoints() {
  static const Points3f points = geometry::SampleSurface(Mesh(), kModelPoints, 1).value();
  return points;
}

geometry::Rigid3d Truth() {
  geometry::Rigid3d pose;
  pose.rotation = Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 0.4, 0.2).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.02, -0.01, 0.7);
  return pose;
}

// 5 mm and 3° away from the truth: a typical good estimate.
geometry::Rigid3d Estimate() {
  geometry::Rigid3d pose = Truth();
  pose.rotation =
      Eigen::AngleAxisd(3.0 * std::numbers::pi / 180, Eigen::Vector3d(0.3, 1, 0).normalized()) * pose.rotation;
  pose.translation += Eigen::Vector3d(0.003, -0.002, 0.0035);
  return pose;
}

// The one-call API: after the first call the model's tree comes from AddSError's cache (a byte
// comparison of the points against the cached copy).
void BM_AddSKdTree(benchmark::State& state) {
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) benchmark::DoNotOptimize(eval::AddSError(ModelPoints(), estimate, truth));
  state.counters["points"] = kModelPoints;
}
BENCHMARK(BM_AddSKdTree)->Unit(benchmark::kMicrosecond);

// A fresh tree for every call (a model seen once): the build plus one query.
void BM_AddSBuildAndQuery(benchmark::State& state) {
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) benchmark::DoNotOptimize(eval::AddSIndex(ModelPoints()).Error(estimate, truth));
  state.counters["points"] = kModelPoints;
}
BENCHMARK(BM_AddSBuildAndQuery)->Unit(benchmark::kMicrosecond);

// The same with the model's k-d tree built once (eval::AddSIndex), as the dataset evaluation does.
void BM_AddSPrebuiltIndex(benchmark::State& state) {
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  const eval::AddSIndex index(ModelPoints());
  for (auto _ : state) benchmark::DoNotOptimize(index.Error(estimate, truth));
  state.counters["points"] = kModelPoints;
}
BENCHMARK(BM_AddSPrebuiltIndex)->Unit(benchmark::kMicrosecond);

void BM_AddSBruteForce(benchmark::State& state) {
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) benchmark::DoNotOptimize(eval::AddSErrorBruteForce(ModelPoints(), estimate, truth));
  state.counters["points"] = kModelPoints;
}
BENCHMARK(BM_AddSBruteForce)->Unit(benchmark::kMicrosecond);

void BM_Add(benchmark::State& state) {
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) benchmark::DoNotOptimize(eval::AddError(ModelPoints(), estimate, truth));
}
BENCHMARK(BM_Add)->Unit(benchmark::kMicrosecond);

// The model's symmetry set: 0 none, 1 three discrete half-turns, 2 continuous about z + a flip.
std::vector<geometry::Rigid3d> Symmetries(int kind) {
  io::BopModelInfo info;
  auto half_turn = [](const Eigen::Vector3d& axis) {
    geometry::Rigid3d s;
    s.rotation = Eigen::AngleAxisd(std::numbers::pi, axis).toRotationMatrix();
    return s;
  };
  if (kind == 1) {
    info.symmetries_discrete = {half_turn(Eigen::Vector3d::UnitX()), half_turn(Eigen::Vector3d::UnitY()),
                                half_turn(Eigen::Vector3d::UnitZ())};
  }
  if (kind == 2) {
    info.symmetries_discrete = {half_turn(Eigen::Vector3d::UnitX())};
    info.symmetries_continuous = {{Eigen::Vector3d::UnitZ(), Eigen::Vector3d::Zero()}};
  }
  return eval::SymmetryTransformations(info);
}

void BM_Mssd(benchmark::State& state) {
  const std::vector<geometry::Rigid3d> symmetries = Symmetries(static_cast<int>(state.range(0)));
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) benchmark::DoNotOptimize(eval::MssdError(ModelPoints(), estimate, truth, symmetries));
  state.counters["symmetries"] = static_cast<double>(symmetries.size());
}
BENCHMARK(BM_Mssd)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

void BM_Mspd(benchmark::State& state) {
  const std::vector<geometry::Rigid3d> symmetries = Symmetries(static_cast<int>(state.range(0)));
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  for (auto _ : state) {
    benchmark::DoNotOptimize(eval::MspdError(ModelPoints(), estimate, truth, symmetries, YcbCamera()));
  }
  state.counters["symmetries"] = static_cast<double>(symmetries.size());
}
BENCHMARK(BM_Mspd)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

// One VSD error: both renderings at 640×480 and the ten τ, against a test depth that is the
// ground-truth rendering.
void BM_VsdPerPose(benchmark::State& state) {
  const geometry::CameraIntrinsics camera = YcbCamera();
  const geometry::Rigid3d truth = Truth(), estimate = Estimate();
  const cv::Mat test = render::RenderDepth(Mesh(), truth, camera).value();
  for (auto _ : state) {
    benchmark::DoNotOptimize(eval::VsdError(Mesh(), estimate, truth, test, camera, 0.13).value());
  }
  state.counters["triangles"] = static_cast<double>(Mesh().faces.rows());
}
BENCHMARK(BM_VsdPerPose)->Unit(benchmark::kMillisecond);

// VSD without the renderings (three depth images given).
void BM_VsdFromDepth(benchmark::State& state) {
  const geometry::CameraIntrinsics camera = YcbCamera();
  const cv::Mat test = render::RenderDepth(Mesh(), Truth(), camera).value();
  const cv::Mat est = render::RenderDepth(Mesh(), Estimate(), camera).value();
  for (auto _ : state) benchmark::DoNotOptimize(eval::VsdFromDepth(test, est, test, camera, 0.13));
}
BENCHMARK(BM_VsdFromDepth)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace posevote
