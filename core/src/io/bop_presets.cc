#include "posevote/io/bop_presets.h"

#include <algorithm>
#include <cctype>
#include <numeric>
#include <utility>

namespace posevote::io {

namespace {

std::vector<int> Range(int first, int last) {
  std::vector<int> ids(static_cast<std::size_t>(last - first + 1));
  std::iota(ids.begin(), ids.end(), first);
  return ids;
}

BopDatasetPreset Preset(std::string name, std::string description, std::string split, std::string camera_file,
                        std::vector<int> symmetric_obj_ids, double depth_scale_mm, int width, int height,
                        std::string models_dir) {
  BopDatasetPreset p;
  p.name = std::move(name);
  p.description = std::move(description);
  p.split = std::move(split);
  p.camera_file = std::move(camera_file);
  p.targets_file = "test_targets_bop19.json";
  p.symmetric_obj_ids = std::move(symmetric_obj_ids);
  p.depth_scale_mm = depth_scale_mm;
  p.width = width;
  p.height = height;
  p.models_dir = std::move(models_dir);
  return p;
}

// Sources, per value: docs/datasets.md, "Dataset presets". LineMOD's 10, 11: eggbox, glue;
// YCB-Video's 13, 16, 19, 20, 21: bowl, wood block, large and extra-large clamp, foam brick.
std::vector<BopDatasetPreset> MakePresets() {
  return {
      Preset("lm", "LineMOD (BOP lm)", "test", "camera.json", {10, 11}, 1.0, 640, 480, "models"),
      Preset("lmo", "Occlusion LineMOD (BOP lmo)", "test", "camera.json", {10, 11}, 1.0, 640, 480, "models"),
      Preset("mp6d", "MP6D (metal parts; in BOP layout)", "test", "", Range(1, 20), 1.0, 640, 480, "models"),
      Preset("tless", "T-LESS (BOP tless, Primesense test images, CAD models)", "test_primesense",
             "camera_primesense.json", Range(1, 30), 0.1, 720, 540, "models_cad"),
      Preset("ycbv", "YCB-Video (BOP ycbv)", "test", "camera_uw.json", {13, 16, 19, 20, 21}, 0.1, 640, 480, "models"),
  };
}

}  // namespace

const std::vector<BopDatasetPreset>& BopDatasetPresets() {
  static const std::vector<BopDatasetPreset> presets = MakePresets();
  return presets;
}

const BopDatasetPreset* FindBopDatasetPreset(std::string_view name) {
  for (const BopDatasetPreset& preset : BopDatasetPresets()) {
    if (preset.name == name) return &preset;
  }
  return nullptr;
}

const BopDatasetPreset* DetectBopDatasetPreset(const std::filesystem::path& root) {
  std::filesystem::path p = root.lexically_normal();
  std::string name = p.filename().string();
  if (name.empty()) name = p.parent_path().filename().string();  // "ycbv/" → "ycbv"
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return FindBopDatasetPreset(name);
}

}  // namespace posevote::io
