// Private to io: what the files of the BOP reader share. Each file holds one kind of BOP file:
//   bop.cc           the dataset: its folder layout, Open, frames, models, targets (BopDataset);
//   bop_json.cc      JSON values (rotations, translations in mm, cam_K), camera and models_info;
//   bop_scene.cc     a scene's scene_camera, scene_gt and scene_gt_info files;
//   bop_images.cc    finding and reading a frame's colour and depth images;
//   bop_targets.cc   target lists (test_targets_bop19.json);
//   bop_validate.cc  ValidateDataset.
// The writer is bop_writer.cc, the presets bop_presets.cc, the results CSV results.cc.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <new>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "json_file.h"
#include "posevote/io/bop.h"
#include "posevote/io/model_check.h"
#include "text_file.h"

namespace posevote::io {

// The names every file of the reader uses (in io's namespace, as the single bop.cc had them).
namespace fs = std::filesystem;
using internal::Checked;
using internal::FileProblem;
using internal::JsonChecker;
using internal::KeyPath;
using nlohmann::json;
using util::StatusCode;

namespace bop_internal {

// --- bop_json.cc ---------------------------------------------------------------------------

// BOP files are in millimetres.
constexpr double kMetresPerMillimetre = 0.001;
// A BOP rotation written with 6+ significant digits is orthonormal far better than this.
constexpr double kRotationTolerance = 1e-3;

// A JSON key or folder name that is a non-negative decimal integer (a BOP id), or -1.
int ParseId(std::string_view text);

bool Exists(const fs::path& path);

// "1..15" for a contiguous range, else the ids (at most 12 of them).
std::string DescribeIds(const std::map<int, BopModelInfo>& models);

// A 3×3 row-major rotation from 9 numbers; a problem when it is not a rotation.
bool ReadRotation(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  Eigen::Matrix3d& rotation);

// A translation from 3 numbers in mm, returned in metres.
bool ReadTranslationMm(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                       Eigen::Vector3d& translation_m);

// A number that must be > 0.
bool ReadPositive(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  double& out);

// Fills fx, fy, cx, cy from a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1] (row-major 9 numbers).
bool ReadCamK(const JsonChecker& check, const json& object, const KeyPath& key, geometry::CameraIntrinsics& camera);

// camera[_TYPE].json: {cx, cy, fx, fy, width, height, depth_scale} (or cam_K instead of fx...).
void ParseCamera(const json& root, const JsonChecker& check, BopCamera& camera);

void ParseModelsInfo(const json& root, const JsonChecker& check, std::map<int, BopModelInfo>& models,
                     std::vector<FileProblem>& problems);

// --- bop_scene.cc --------------------------------------------------------------------------

struct ImageSlot {
  BopImageInfo info;
  std::optional<std::size_t> problem;  // index of the image's first problem in SceneData::problems
};

struct SceneData {
  std::optional<FileProblem> failure;  // the scene cannot be used at all
  std::vector<FileProblem> problems;   // every problem of its JSON files
  std::vector<ImageSlot> images;       // ascending im_id
  bool has_ground_truth = false;

  ImageSlot* Find(int im_id) {
    const auto it = std::lower_bound(images.begin(), images.end(), im_id,
                                     [](const ImageSlot& slot, int id) { return slot.info.im_id < id; });
    return it != images.end() && it->info.im_id == im_id ? &*it : nullptr;
  }
  const ImageSlot* Find(int im_id) const { return const_cast<SceneData*>(this)->Find(im_id); }
};

struct SceneSlot {
  int scene_id = 0;
  fs::path path;
  std::once_flag parsed;
  SceneData data;
};

// The parsed (or not) JSON files of a scene folder; nullopt for an optional file that is absent.
struct SceneJson {
  Checked<json> camera;
  std::optional<Checked<json>> gt;
  std::optional<Checked<json>> info;
};

SceneData ParseSceneJson(const fs::path& scene_path, SceneJson files, int scene_id, const BopCamera& camera,
                         const std::map<int, BopModelInfo>& models);

SceneData ParseScene(const fs::path& scene_path, int scene_id, const BopCamera& camera,
                     const std::map<int, BopModelInfo>& models);

// --- bop_images.cc -------------------------------------------------------------------------

using Names = std::span<const char* const>;
constexpr std::array<const char*, 2> kColorDirs = {"rgb", "gray"};
constexpr std::array<const char*, 4> kColorExts = {".png", ".jpg", ".jpeg", ".tif"};
constexpr std::array<const char*, 1> kDepthDirs = {"depth"};
constexpr std::array<const char*, 2> kDepthExts = {".png", ".tif"};

// The first existing SCENE/DIR/STEM.EXT over dirs × exts, or the first candidate (for messages).
std::pair<fs::path, bool> FindImage(const fs::path& scene_path, Names dirs, const std::string& stem, Names exts);

FileProblem ImageProblem(StatusCode code, const fs::path& path, std::string message);

FileProblem MissingImage(const fs::path& path, const std::string& also);

// The header read and checked (no wider or taller than the camera, no more than kMaxImagePixels),
// then the image decoded and its size checked against the header.
// With `expected` (another image of the same frame, named by expected_source), the header must
// give exactly that size, also checked before decoding.
Checked<cv::Mat> ReadImageWithinCamera(const fs::path& path, int flags, int camera_width, int camera_height,
                                       const std::string& camera_source,
                                       const std::optional<cv::Size>& expected = std::nullopt,
                                       const std::string& expected_source = "");

std::string DescribeType(const cv::Mat& image);

// --- bop_targets.cc ------------------------------------------------------------------------

// Every problem of a targets file's JSON; the targets that parsed.
std::vector<BopTarget> ParseTargetsJson(Checked<json> root, const std::string& file,
                                        std::vector<FileProblem>& problems);

std::vector<BopTarget> ParseTargets(const fs::path& path, std::vector<FileProblem>& problems);

// --- bop.cc --------------------------------------------------------------------------------

// Reads the dataset-level files into `impl`; every problem goes to `problems` (Open stops at
// the first, ValidateDataset reports them all).
void OpenInto(BopDataset::Impl& impl, std::vector<FileProblem>& problems);

}  // namespace bop_internal

// What a BopDataset holds (bop.cc; bop_validate.cc reads it too).

struct BopDataset::Impl {
  std::filesystem::path root;
  BopDatasetOptions options;
  std::filesystem::path camera_path;
  BopCamera camera;
  std::filesystem::path models_path;
  std::map<int, BopModelInfo> models;
  std::vector<int> scene_ids;
  std::map<int, std::unique_ptr<bop_internal::SceneSlot>> scenes;
  // The models read so far (LoadCheckedModel), each read and checked once.
  mutable std::mutex models_mutex;
  mutable std::map<int, std::shared_ptr<const CheckedModel>> checked_models;

  // The parsed scene, or nullptr for an unknown scene id. Thread-safe; parses once.
  const bop_internal::SceneData* Scene(int scene_id) const {
    const auto it = scenes.find(scene_id);
    if (it == scenes.end()) return nullptr;
    bop_internal::SceneSlot& slot = *it->second;
    std::call_once(slot.parsed, [&] {
      // Nothing may escape: an exception leaving std::call_once unwinds through glibc's
      // pthread_once, and under memory pressure glibc cannot load the unwinder for its own frames
      // ("libgcc_s.so.1 must be installed for unwinding to work") and aborts. The message of an
      // out-of-memory failure is built before the parse, so the handler allocates nothing.
      const char* doing = "reading the scene's JSON files (scene_camera, scene_gt, scene_gt_info)";
      internal::FileProblem out_of_memory = internal::OutOfMemory(slot.path.string(), doing);
      try {
        slot.data = bop_internal::ParseScene(slot.path, slot.scene_id, camera, models);
      } catch (const std::bad_alloc&) {
        slot.data.failure = std::move(out_of_memory);
      }
    });
    return &slot.data;
  }
  internal::FileProblem UnknownScene(int scene_id) const {
    return internal::FileProblem::At(util::StatusCode::kNotFound, (root / options.split).string(), 0, 0, "",
                           "no scene " + BopId(scene_id) + " in this split");
  }
  internal::Checked<const bop_internal::ImageSlot*> Image(int scene_id, int im_id) const;
  internal::Checked<BopFrame> Load(int scene_id, const bop_internal::ImageSlot& slot,
                                   const BopFrameOptions& options) const;
};

}  // namespace posevote::io
