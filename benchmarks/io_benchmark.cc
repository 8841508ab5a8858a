// BOP dataset timings (io/bop.h) on a synthetic dataset with 100k image entries, written once
// to a temporary folder: opening (no scene file is parsed), the first access of a scene (its
// scene_camera.json and scene_gt.json parsed), and a lookup in a parsed scene.
// Two layouts of the same 100k images: one scene of 100k, and 100 scenes of 1000.
// Run: build/bin/io_benchmark
#include <benchmark/benchmark.h>
#include <stdlib.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "posevote/io/bop.h"
#include "posevote/util/check.h"

namespace posevote::io {
namespace {

namespace fs = std::filesystem;

constexpr int kNumImages = 100000;
constexpr int kObjectsPerImage = 3;

void WriteText(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

// A BOP dataset without images: camera.json, models_info.json and, per scene,
// scene_camera.json and scene_gt.json with `images_per_scene` entries each.
class SyntheticDataset {
 public:
  explicit SyntheticDataset(int num_scenes) {
    std::string pattern = (fs::temp_directory_path() / "posevote_io_benchmark_XXXXXX").string();
    PV_CHECK(mkdtemp(pattern.data()) != nullptr);
    root_ = pattern;
    WriteText(root_ / "camera.json",
              R"({"cx": 312.9869, "cy": 241.3109, "depth_scale": 0.1, "fx": 1066.778, "fy": 1067.487, )"
              R"("height": 480, "width": 640})");
    std::string info = "{";
    for (int obj_id = 1; obj_id <= 21; ++obj_id) {
      info += std::string(obj_id == 1 ? "" : ", ") + "\"" + std::to_string(obj_id) +
              R"(": {"diameter": 172.063, "min_x": -51.1, "min_y": -51.2, "min_z": -70.3, )"
              R"("size_x": 102.2, "size_y": 102.4, "size_z": 140.6})";
    }
    WriteText(root_ / "models" / "models_info.json", info + "}");
    const int images_per_scene = kNumImages / num_scenes;
    for (int scene = 0; scene < num_scenes; ++scene) {
      std::string cameras = "{\n", gts = "{\n";
      for (int im = 0; im < images_per_scene; ++im) {
        const std::string key = "  \"" + std::to_string(im) + "\": ";
        const std::string separator = im + 1 < images_per_scene ? ",\n" : "\n";
        cameras +=
            key +
            R"({"cam_K": [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0], "depth_scale": 0.1})" +
            separator;
        gts += key + "[";
        for (int k = 0; k < kObjectsPerImage; ++k) {
          gts += std::string(k == 0 ? "" : ", ") +
                 R"({"cam_R_m2c": [0.0423, -0.9744, 0.2208, -0.6587, -0.1935, -0.7271, 0.7513, -0.1148, -0.6498], )"
                 R"("cam_t_m2c": [-42.7913, 98.4311, 1021.5893], "obj_id": )" +
                 std::to_string(1 + (im + k) % 21) + "}";
        }
        gts += "]" + separator;
      }
      const fs::path scene_path = root_ / "test" / BopId(scene);
      WriteText(scene_path / "scene_camera.json", cameras + "}\n");
      WriteText(scene_path / "scene_gt.json", gts + "}\n");
    }
  }
  ~SyntheticDataset() { fs::remove_all(root_); }
  const fs::path& root() const { return root_; }

 private:
  fs::path root_;
};

// Written on first use, removed at exit.
const SyntheticDataset& Dataset(int num_scenes) {
  if (num_scenes == 1) {
    static const SyntheticDataset one(1);
    return one;
  }
  static const SyntheticDataset hundred(100);
  PV_CHECK(num_scenes == 100);
  return hundred;
}

void BM_OpenDataset(benchmark::State& state) {
  const fs::path& root = Dataset(static_cast<int>(state.range(0))).root();
  for (auto _ : state) {
    util::Result<BopDataset> dataset = BopDataset::Open(root);
    PV_CHECK(dataset.ok());
    benchmark::DoNotOptimize(dataset->scene_ids().size());
  }
  state.counters["images"] = kNumImages;
  state.counters["scenes"] = static_cast<double>(state.range(0));
}
BENCHMARK(BM_OpenDataset)->Arg(1)->Arg(100)->Unit(benchmark::kMillisecond);

// Open, then touch every scene: all 100k entries of scene_camera.json and scene_gt.json parsed.
void BM_OpenAndParseAllScenes(benchmark::State& state) {
  const fs::path& root = Dataset(static_cast<int>(state.range(0))).root();
  for (auto _ : state) {
    util::Result<BopDataset> dataset = BopDataset::Open(root);
    PV_CHECK(dataset.ok());
    std::size_t images = 0;
    for (int scene_id : dataset->scene_ids()) images += dataset->ImageIds(scene_id)->size();
    PV_CHECK(images == kNumImages);
  }
  state.counters["images"] = kNumImages;
  state.counters["images_per_s"] = benchmark::Counter(kNumImages, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_OpenAndParseAllScenes)->Arg(1)->Arg(100)->Unit(benchmark::kMillisecond)->Iterations(3);

// The annotations of one image of an already parsed scene (a copy of its entry).
void BM_ImageInfo(benchmark::State& state) {
  util::Result<BopDataset> dataset = BopDataset::Open(Dataset(1).root());
  PV_CHECK(dataset.ok() && dataset->ImageIds(0).ok());
  int im_id = 0;
  for (auto _ : state) {
    util::Result<BopImageInfo> info = dataset->ImageInfo(0, im_id);
    benchmark::DoNotOptimize(info->ground_truth.size());
    im_id = (im_id + 7919) % kNumImages;
  }
}
BENCHMARK(BM_ImageInfo);

}  // namespace
}  // namespace posevote::io
