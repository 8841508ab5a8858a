// Benchmarks of the frame preprocessing (core/geometry): hole filling [Ku2018], normals (the
// normalSpeed port and PCL's integral image), sampling + back-projection, the [RandLA-Net] kNN
// pyramid, [FFB6D]'s fusion indices, and one whole frame as Pipeline::Preprocess runs it.
//
// Input: one synthetic 640×480 YCB-Video-like depth frame (K1 intrinsics): a tilted table plane at
// about 1 m with three spheres and a box in front, 8 % of the pixels dropped at random plus
// twelve 12×12 px holes. 12 800 sampled points, 4 levels, 16 neighbours. The argument is the
// thread count (std::thread, explicit); OpenCV's filters use OpenCV's own pool either way. "CPU"
// is the process's CPU time, all threads together: on an idle machine, wall ≈ CPU / cores at best.
//
//   build/bin/geometry_benchmark --benchmark_min_time=0.5
//   build/bin/geometry_benchmark --benchmark_repetitions=20 --benchmark_min_time=0.05
//       --benchmark_report_aggregates_only=true     (one line: median and min of 20 short runs)
//
// Page faults: a frame allocates several full-size images (the outputs, BackProject's xyz map).
// With glibc's defaults, same-sized blocks above its adaptive mmap threshold are mapped and
// unmapped every frame, and on the build VM the page faults of that cost as much as the work.
// The posevote executable keeps them on the heap (util::ConfigureAllocatorForLargeBuffers, called
// by nn::ConfigureTorchRuntime at start-up), and so does this benchmark, before main.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

#include "posevote/geometry/depth.h"
#include "posevote/geometry/fill.h"
#include "posevote/geometry/normals.h"
#include "posevote/geometry/pyramid.h"
#include "posevote/util/allocator.h"
#include "posevote/util/check.h"

namespace posevote::geometry {
namespace {

// As the posevote process runs (see the file comment); static initialisation, before any frame.
[[maybe_unused]] const bool kAllocatorConfigured = (util::ConfigureAllocatorForLargeBuffers(), true);

constexpr int kNumPoints = 12800;

CameraIntrinsics YcbCamera() { return {1066.778, 1067.487, 312.9869, 241.3109, 640, 480}; }

// Ray-cast depth of the scene described in the file comment, with holes.
cv::Mat SyntheticDepth() {
  const CameraIntrinsics cam = YcbCamera();
  const Eigen::Vector3d plane_normal = Eigen::Vector3d(0, -0.8, -0.6).normalized();
  const double plane_offset = plane_normal.dot(Eigen::Vector3d(0, 0.1, 1.1));
  struct Sphere {
    Eigen::Vector3d center;
    double radius;
  };
  const std::vector<Sphere> spheres = {
      {{-0.12, 0.02, 0.85}, 0.06}, {{0.05, -0.04, 0.9}, 0.05}, {{0.15, 0.05, 0.8}, 0.07}};
  const Eigen::Vector3d box_min(-0.05, 0.03, 0.75), box_max(0.05, 0.12, 0.85);
  cv::Mat depth(cam.height, cam.width, CV_32F, cv::Scalar(0));
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d ray((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);  // z = 1: t is the depth
      double z = 0;
      const double denom = plane_normal.dot(ray);
      if (std::abs(denom) > 1e-9 && plane_offset / denom > 0) z = plane_offset / denom;
      for (const Sphere& s : spheres) {
        const double a = ray.squaredNorm(), b = -2 * ray.dot(s.center),
                     c = s.center.squaredNorm() - s.radius * s.radius;
        const double disc = b * b - 4 * a * c;
        if (disc >= 0) {
          const double t = (-b - std::sqrt(disc)) / (2 * a);
          if (t > 0 && (z == 0 || t < z)) z = t;
        }
      }
      double t_near = 0, t_far = 1e9;
      bool hit = true;
      for (int d = 0; d < 3 && hit; ++d) {
        double t0 = box_min[d] / ray[d], t1 = box_max[d] / ray[d];
        if (t0 > t1) std::swap(t0, t1);
        t_near = std::max(t_near, t0);
        t_far = std::min(t_far, t1);
        hit = t_near <= t_far;
      }
      if (hit && t_near > 0 && (z == 0 || t_near < z)) z = t_near;
      depth.at<float>(v, u) = static_cast<float>(z);
    }
  }
  std::mt19937 rng(3);
  std::bernoulli_distribution drop(0.08);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      if (drop(rng)) depth.at<float>(v, u) = 0;
    }
  }
  std::uniform_int_distribution<int> row(20, cam.height - 40), col(20, cam.width - 40);
  for (int h = 0; h < 12; ++h) depth(cv::Rect(col(rng), row(rng), 12, 12)).setTo(0);
  return depth;
}

// Every benchmark: process CPU time, milliseconds, and a "min" statistic over repetitions (on a
// shared machine the fastest repetition is the closest to the machine's own speed).
void Common(benchmark::internal::Benchmark* b) {
  b->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond)->ComputeStatistics("min", [](const std::vector<double>& v) {
    return *std::min_element(v.begin(), v.end());
  });
}

const cv::Mat& Depth() {
  static const cv::Mat depth = SyntheticDepth();
  return depth;
}

const cv::Mat& FilledDepth() {
  static const cv::Mat filled = FillDepthHoles(Depth()).value();
  return filled;
}

// The sampled points of the filled frame.
const Points3f& SampledPoints() {
  static const Points3f points = [] {
    const cv::Mat xyz = BackProject(FilledDepth(), YcbCamera()).value();
    const std::vector<int> pixels = SampleValidPixels(FilledDepth(), kNumPoints, 0).value();
    Points3f p(kNumPoints, 3);
    for (int i = 0; i < kNumPoints; ++i) {
      const cv::Vec3f& x = xyz.at<cv::Vec3f>(pixels[i] / xyz.cols, pixels[i] % xyz.cols);
      p.row(i) << x[0], x[1], x[2];
    }
    return p;
  }();
  return points;
}

void BM_FillHoles(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(FillDepthHoles(Depth()));
  state.counters["pixels"] = static_cast<double>(Depth().total());
}
BENCHMARK(BM_FillHoles)->Apply(Common);

// One body for the normal estimators, one capture per `preprocess.normals` key.
void BM_Normals(benchmark::State& state, const std::string& key) {
  const int threads = static_cast<int>(state.range(0));
  const cv::Mat xyz = BackProject(FilledDepth(), YcbCamera()).value();
  for (auto _ : state) {
    if (key == "pcl") {
      benchmark::DoNotOptimize(PclIntegralImageNormals(xyz));
    } else {
      benchmark::DoNotOptimize(ReferenceNormals(FilledDepth(), YcbCamera(), {}, threads));
    }
  }
}
BENCHMARK_CAPTURE(BM_Normals, reference, std::string("reference"))->Arg(1)->Arg(2)->Apply(Common);
BENCHMARK_CAPTURE(BM_Normals, pcl, std::string("pcl"))->Arg(1)->Apply(Common);

void BM_BackProjectAndSample(benchmark::State& state) {
  for (auto _ : state) {
    benchmark::DoNotOptimize(BackProject(FilledDepth(), YcbCamera()));
    benchmark::DoNotOptimize(SampleValidPixels(FilledDepth(), kNumPoints, 0));
  }
}
BENCHMARK(BM_BackProjectAndSample)->Apply(Common);

// The 4-level pyramid; "ffb6d" adds the 7 fusion stages (their cost is the difference).
void BM_Pyramid(benchmark::State& state, bool fusion_indices) {
  const int threads = static_cast<int>(state.range(0));
  const cv::Mat xyz = BackProject(FilledDepth(), YcbCamera()).value();
  PyramidOptions options;
  options.fusion_indices = fusion_indices;
  for (auto _ : state) benchmark::DoNotOptimize(BuildPointPyramid(SampledPoints(), options, xyz, threads));
  state.counters["points"] = kNumPoints;
}
BENCHMARK_CAPTURE(BM_Pyramid, randla, false)->Arg(1)->Arg(2)->Apply(Common);
BENCHMARK_CAPTURE(BM_Pyramid, ffb6d, true)->Arg(1)->Arg(2)->Apply(Common);

// One frame as Pipeline::Preprocess runs it with fill_holes: true, normals: reference and the
// default pyramid: fill → back-project → sample → normals → gather → pyramid ("ffb6d": with
// fusion indices).
void BM_Frame(benchmark::State& state, bool fusion_indices) {
  const int threads = static_cast<int>(state.range(0));
  PyramidOptions options;
  options.fusion_indices = fusion_indices;
  for (auto _ : state) {
    const cv::Mat filled = FillDepthHoles(Depth()).value();
    const cv::Mat xyz = BackProject(filled, YcbCamera()).value();
    const std::vector<int> pixels = SampleValidPixels(filled, kNumPoints, 0).value();
    Points3f points(kNumPoints, 3);
    Eigen::VectorXi pixel_index(kNumPoints);
    for (int i = 0; i < kNumPoints; ++i) {
      const cv::Vec3f& x = xyz.at<cv::Vec3f>(pixels[i] / xyz.cols, pixels[i] % xyz.cols);
      points.row(i) << x[0], x[1], x[2];
      pixel_index[i] = pixels[i];
    }
    const cv::Mat normal_map = ReferenceNormals(filled, YcbCamera(), {}, threads).value();
    benchmark::DoNotOptimize(GatherNormals(normal_map, pixel_index));
    benchmark::DoNotOptimize(BuildPointPyramid(points, options, xyz, threads));
  }
  state.counters["points"] = kNumPoints;
}
BENCHMARK_CAPTURE(BM_Frame, randla, false)->Arg(1)->Arg(2)->Apply(Common);
BENCHMARK_CAPTURE(BM_Frame, ffb6d, true)->Arg(1)->Arg(2)->Apply(Common);

}  // namespace
}  // namespace posevote::geometry
