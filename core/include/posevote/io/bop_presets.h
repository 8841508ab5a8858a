// What the papers' tables assume about the public BOP datasets (`posevote eval --preset`): the
// objects scored with ADD-S in ADD(-S), the test split and its targets file, the camera file,
// the depth scale and the image size of the test images, the models the pipeline reads and the
// ones the scorer reads. docs/datasets.md gives the source of every value.
//
// Thread-safety: immutable data.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace posevote::io {

struct BopDatasetPreset {
  std::string name;                                // ycbv, lm, lmo, tless, mp6d
  std::string description;                         // "YCB-Video (BOP ycbv)"
  std::string split;                               // the test split folder
  std::string camera_file;                         // under the root ("" = the reader's choice)
  std::string targets_file;                        // under the root
  std::vector<int> symmetric_obj_ids;              // scored with ADD-S in ADD(-S) and the BOP "ad" error
  double depth_scale_mm = 1.0;                     // mm per depth png unit of the test images
  int width = 640, height = 480;                   // the test images
  std::string models_dir = "models";               // the meshes (and keypoints) the pipeline reads
  std::string scoring_models_dir = "models_eval";  // the meshes the scorer reads (BOP's)
};

// Every preset, in name order.
const std::vector<BopDatasetPreset>& BopDatasetPresets();
// The preset named `name` (exactly, lower case), or nullptr.
const BopDatasetPreset* FindBopDatasetPreset(std::string_view name);
// The preset whose name is the dataset folder's own name (`root`'s last component, lower-cased,
// trailing separators ignored: /data/bop/ycbv/ → ycbv), or nullptr.
const BopDatasetPreset* DetectBopDatasetPreset(const std::filesystem::path& root);

}  // namespace posevote::io
