// Rasteriser and synthetic-frame timings at 640×480 (render/rasterizer.h, synth/scene.h).
// Run: build/bin/render_benchmark
#include <benchmark/benchmark.h>

#include <cstdint>

#include "posevote/geometry/mesh.h"
#include "posevote/synth/scene.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

namespace posevote {
namespace {

geometry::CameraIntrinsics YcbCamera() { return {1066.778, 1067.487, 312.9869, 241.3109, 640, 480}; }

// The objects and table of one synthetic frame, drawn into cleared buffers each iteration.
void BM_RasterizeSyntheticScene(benchmark::State& state) {
  const int num_objects = static_cast<int>(state.range(0));
  const pipeline::ObjectSet objects = synth::MakeSyntheticObjects(num_objects).value();
  synth::SyntheticSceneOptions options;
  options.table = false;
  const pipeline::Frame frame = synth::RenderSyntheticFrame(objects, options, 1).value();
  render::Rasterizer rasterizer = render::Rasterizer::Create(frame.camera).value();
  geometry::TriangleMesh table;
  table.vertices.resize(4, 3);
  table.vertices << -1, -1, 1.5, 1, -1, 1.5, 1, 1, 1.5, -1, 1, 1.5;
  table.faces.resize(2, 3);
  table.faces << 0, 1, 2, 0, 2, 3;
  std::int64_t triangles = 2;
  for (const auto& gt : frame.ground_truth) triangles += objects.at(gt.obj_id).faces.rows();
  for (auto _ : state) {
    rasterizer.Clear();
    for (const auto& gt : frame.ground_truth) {
      const auto& object = objects.at(gt.obj_id);
      benchmark::DoNotOptimize(
          rasterizer.Draw(synth::ObjectMesh(object), gt.cam_from_obj, gt.obj_id, cv::Vec3b(200, 100, 50)));
    }
    benchmark::DoNotOptimize(rasterizer.Draw(table, geometry::Rigid3d(), 0, cv::Vec3b(150, 150, 150)));
    benchmark::ClobberMemory();
  }
  state.counters["triangles"] = static_cast<double>(triangles);
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RasterizeSyntheticScene)->Arg(1)->Arg(4)->Arg(8)->Unit(benchmark::kMillisecond);

// One cylinder of `segments` corners per circle (subdivided, so the triangle count grows with
// segments), 0.7 m away: cost per triangle at a fixed silhouette.
void BM_RenderDepthCylinder(benchmark::State& state) {
  const int segments = static_cast<int>(state.range(0));
  const geometry::TriangleMesh mesh = synth::MakeCylinder(0.05, 0.15, segments, 0.005);
  geometry::Rigid3d pose;
  pose.rotation = Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 0.4, 0.2).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0, 0, 0.7);
  render::Rasterizer rasterizer = render::Rasterizer::Create(YcbCamera()).value();
  for (auto _ : state) {
    rasterizer.Clear();
    benchmark::DoNotOptimize(rasterizer.Draw(mesh, pose, 1, cv::Vec3b(255, 255, 255)));
    benchmark::ClobberMemory();
  }
  state.counters["triangles"] = static_cast<double>(mesh.faces.rows());
}
BENCHMARK(BM_RenderDepthCylinder)->Arg(32)->Arg(128)->Arg(512)->Unit(benchmark::kMillisecond);

// The whole synthetic frame: placement, rendering, per-object visibility checks, table.
void BM_RenderSyntheticFrame(benchmark::State& state) {
  const pipeline::ObjectSet objects = synth::MakeSyntheticObjects(static_cast<int>(state.range(0))).value();
  const synth::SyntheticSceneOptions options;
  std::uint64_t seed = 0;
  for (auto _ : state) benchmark::DoNotOptimize(synth::RenderSyntheticFrame(objects, options, seed++));
}
BENCHMARK(BM_RenderSyntheticFrame)->Arg(4)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace posevote
