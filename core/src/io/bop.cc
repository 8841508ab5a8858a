// BOP datasets: dataset-level files at Open, scene JSON files parsed lazily once per scene,
// images read on demand. See io/bop.h for the contract.
#include "posevote/io/bop.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <mutex>
#include <new>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <span>
#include <string_view>
#include <system_error>
#include <tuple>
#include <utility>

#include "image_header.h"
#include "json_file.h"
#include "ply_internal.h"
#include "posevote/io/dataset_record.h"
#include "posevote/io/model_check.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"
#include "text_file.h"

namespace posevote::io {

namespace fs = std::filesystem;
using internal::Checked;
using internal::FileProblem;
using internal::ImageHeader;
using internal::JsonChecker;
using internal::KeyPath;
using nlohmann::json;
using util::StatusCode;

namespace {

// BOP files are in millimetres.
constexpr double kMetresPerMillimetre = 0.001;
// A BOP rotation written with 6+ significant digits is orthonormal far better than this.
constexpr double kRotationTolerance = 1e-3;

// A JSON key or folder name that is a non-negative decimal integer (a BOP id), or -1.
int ParseId(std::string_view text) {
  if (text.empty() || text.size() > 9 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return -1;
  }
  return static_cast<int>(*internal::ParseInt(text));
}

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec);
}

// "1..15" for a contiguous range, else the ids (at most 12 of them).
std::string DescribeIds(const std::map<int, BopModelInfo>& models) {
  if (models.empty()) return "none";
  const int first = models.begin()->first;
  const int last = models.rbegin()->first;
  if (static_cast<std::size_t>(last - first + 1) == models.size()) {
    return first == last ? std::to_string(first) : std::to_string(first) + ".." + std::to_string(last);
  }
  std::vector<std::string> ids;
  for (const auto& [id, info] : models) {
    if (ids.size() == 12) {
      ids.push_back("...");
      break;
    }
    ids.push_back(std::to_string(id));
  }
  return util::Join(ids, ", ");
}

// --- Values shared by several files ---------------------------------------------------------

// A 3×3 row-major rotation from 9 numbers; a problem when it is not a rotation.
bool ReadRotation(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  Eigen::Matrix3d& rotation) {
  double values[9];
  if (!check.NumbersMember(object, key, name, 9, values)) return false;
  rotation = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(values);
  const double error = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (error > kRotationTolerance || rotation.determinant() < 0) {
    check.Fail(key.Member(name),
               "not a rotation matrix (max |RᵀR − I| = " + internal::FormatDouble(error) +
                   ", det = " + internal::FormatDouble(rotation.determinant()) + ")",
               StatusCode::kInvalidArgument);
    return false;
  }
  return true;
}

// A translation from 3 numbers in mm, returned in metres.
bool ReadTranslationMm(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                       Eigen::Vector3d& translation_m) {
  double values[3];
  if (!check.NumbersMember(object, key, name, 3, values)) return false;
  translation_m = Eigen::Vector3d(values[0], values[1], values[2]) * kMetresPerMillimetre;
  return true;
}

// A number that must be > 0.
bool ReadPositive(const JsonChecker& check, const json& object, const KeyPath& key, std::string_view name,
                  double& out) {
  if (!check.NumberMember(object, key, name, out)) return false;
  if (out > 0) return true;
  check.Fail(key.Member(name), "must be positive, got " + internal::FormatDouble(out), StatusCode::kInvalidArgument);
  return false;
}

// Fills fx, fy, cx, cy from a pinhole matrix [fx 0 cx; 0 fy cy; 0 0 1] (row-major 9 numbers).
bool ReadCamK(const JsonChecker& check, const json& object, const KeyPath& key, geometry::CameraIntrinsics& camera) {
  double k[9];
  if (!check.NumbersMember(object, key, "cam_K", 9, k)) return false;
  if (k[1] != 0 || k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1) {
    check.Fail(key.Member("cam_K"), "expected a pinhole matrix [fx, 0, cx, 0, fy, cy, 0, 0, 1]",
               StatusCode::kInvalidArgument);
    return false;
  }
  if (!(k[0] > 0) || !(k[4] > 0)) {
    check.Fail(key.Member("cam_K"), "focal lengths must be positive", StatusCode::kInvalidArgument);
    return false;
  }
  camera.fx = k[0];
  camera.cx = k[2];
  camera.fy = k[4];
  camera.cy = k[5];
  return true;
}

// --- Dataset-level files -------------------------------------------------------------------

// camera[_TYPE].json: {cx, cy, fx, fy, width, height, depth_scale} (or cam_K instead of fx...).
void ParseCamera(const json& root, const JsonChecker& check, BopCamera& camera) {
  const KeyPath top;
  if (!check.IsObject(root, top)) return;
  geometry::CameraIntrinsics& k = camera.intrinsics;
  if (root.contains("cam_K")) {
    ReadCamK(check, root, top, k);
  } else {
    ReadPositive(check, root, top, "fx", k.fx);
    ReadPositive(check, root, top, "fy", k.fy);
    check.NumberMember(root, top, "cx", k.cx);
    check.NumberMember(root, top, "cy", k.cy);
  }
  for (auto [name, size] : {std::pair{"width", &k.width}, std::pair{"height", &k.height}}) {
    if (check.IntMember(root, top, name, *size) && *size <= 0) {
      check.Fail(top.Member(name), "must be positive, got " + std::to_string(*size), StatusCode::kInvalidArgument);
    }
  }
  if (root.contains("depth_scale")) {
    double scale = 0;
    if (ReadPositive(check, root, top, "depth_scale", scale)) camera.depth_scale = scale;
  }
}

// One models_info.json entry.
void ParseModelInfo(const json& entry, const KeyPath& key, const JsonChecker& check, BopModelInfo& info) {
  if (!check.IsObject(entry, key)) return;
  if (ReadPositive(check, entry, key, "diameter", info.diameter_m)) info.diameter_m *= kMetresPerMillimetre;
  constexpr std::string_view kAxes[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    double value = 0;
    if (check.NumberMember(entry, key, "min_" + std::string(kAxes[a]), value))
      info.min_m[a] = value * kMetresPerMillimetre;
    if (check.NumberMember(entry, key, "size_" + std::string(kAxes[a]), value)) {
      info.size_m[a] = value * kMetresPerMillimetre;
    }
  }
  if (const json* list = check.Member(entry, key, "symmetries_discrete", false)) {
    const KeyPath list_key = key.Member("symmetries_discrete");
    for (std::size_t i = 0; check.IsArray(*list, list_key) && i < list->size(); ++i) {
      double m[16];
      const KeyPath item_key = list_key.Index(i);
      if (!check.Numbers((*list)[i], item_key, 16, m)) continue;
      geometry::Rigid3d symmetry;
      symmetry.rotation = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(m).topLeftCorner<3, 3>();
      symmetry.translation = Eigen::Vector3d(m[3], m[7], m[11]) * kMetresPerMillimetre;
      const double error =
          (symmetry.rotation.transpose() * symmetry.rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
      if (m[12] != 0 || m[13] != 0 || m[14] != 0 || m[15] != 1 || error > kRotationTolerance) {
        check.Fail(item_key, "expected a rigid 4×4 transform (row-major, last row 0 0 0 1)",
                   StatusCode::kInvalidArgument);
        continue;
      }
      info.symmetries_discrete.push_back(symmetry);
    }
  }
  if (const json* list = check.Member(entry, key, "symmetries_continuous", false)) {
    const KeyPath list_key = key.Member("symmetries_continuous");
    for (std::size_t i = 0; check.IsArray(*list, list_key) && i < list->size(); ++i) {
      const KeyPath item_key = list_key.Index(i);
      BopContinuousSymmetry symmetry;
      const bool ok = check.NumbersMember((*list)[i], item_key, "axis", 3, symmetry.axis.data()) &&
                      check.NumbersMember((*list)[i], item_key, "offset", 3, symmetry.offset_m.data());
      if (!ok) continue;
      if (!(symmetry.axis.norm() > 0)) {
        check.Fail(item_key.Member("axis"), "the axis must not be zero", StatusCode::kInvalidArgument);
        continue;
      }
      symmetry.offset_m *= kMetresPerMillimetre;
      info.symmetries_continuous.push_back(symmetry);
    }
  }
  if (const json* source = check.Member(entry, key, "posevote_source", false)) {
    if (source->is_string()) {
      info.posevote_source = source->get<std::string>();
    } else {
      check.Fail(key.Member("posevote_source"), "expected a string, got " + internal::DescribeJson(*source));
    }
  }
}

void ParseModelsInfo(const json& root, const JsonChecker& check, std::map<int, BopModelInfo>& models,
                     std::vector<FileProblem>& problems) {
  const KeyPath top;
  if (!check.IsObject(root, top)) return;
  for (const auto& [name, entry] : root.items()) {
    const KeyPath key = KeyPath::Quoted(name);
    const int obj_id = ParseId(name);
    if (obj_id <= 0) {
      check.Fail(key, "expected an object id (a positive integer) as the key");
      continue;
    }
    const std::size_t before = problems.size();
    BopModelInfo info;
    info.obj_id = obj_id;
    ParseModelInfo(entry, key, check, info);
    if (problems.size() == before) models.emplace(obj_id, std::move(info));
  }
}

// The camera file Open uses (see BopDatasetOptions::camera_file).
Checked<fs::path> ChooseCameraFile(const fs::path& root, const BopDatasetOptions& options) {
  if (!options.camera_file.empty()) {
    if (Exists(root / options.camera_file)) return root / options.camera_file;
    return FileProblem::At(StatusCode::kNotFound, (root / options.camera_file).string(), 0, 0, "",
                           "camera file not found");
  }
  const std::size_t underscore = options.split.find('_');
  if (underscore != std::string::npos) {
    const fs::path typed = root / ("camera" + options.split.substr(underscore) + ".json");
    if (Exists(typed)) return typed;
  }
  if (Exists(root / "camera.json")) return root / "camera.json";
  std::vector<std::string> candidates;
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (util::StartsWith(name, "camera") && util::EndsWith(name, ".json")) candidates.push_back(name);
  }
  std::sort(candidates.begin(), candidates.end());
  if (candidates.size() == 1) return root / candidates[0];
  return FileProblem::At(StatusCode::kNotFound, root.string(), 0, 0, "",
                         candidates.empty() ? "no camera.json (or camera_TYPE.json) in the dataset root"
                                            : "several camera files (" + util::Join(candidates, ", ") +
                                                  "); choose one with BopDatasetOptions::camera_file");
}

// Subfolder names of `folder` that are BOP ids, ascending.
std::vector<int> ListIdFolders(const fs::path& folder) {
  std::vector<int> ids;
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(folder, ec)) {
    const int id = ParseId(entry.path().filename().string());
    if (id >= 0 && entry.is_directory(ec)) ids.push_back(id);
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

}  // namespace

std::string BopId(int id) {
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%06d", id);
  return buffer;
}

// --- Scenes --------------------------------------------------------------------------------
// (In a named namespace: BopDataset::Impl holds them, and it has external linkage.)

namespace bop_internal {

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

}  // namespace bop_internal

namespace {

using bop_internal::ImageSlot;
using bop_internal::SceneData;
using bop_internal::SceneSlot;

// Records that `slot` has a problem from index `before` on, if it has none yet.
void MarkImage(SceneData& scene, ImageSlot& slot, std::size_t before) {
  if (scene.problems.size() > before && !slot.problem) slot.problem = before;
}

void ParseCameraEntry(const JsonChecker& check, const json& entry, const KeyPath& key, BopImageInfo& info) {
  if (!check.IsObject(entry, key)) return;
  if (entry.contains("cam_K")) {
    ReadCamK(check, entry, key, info.camera);
  } else if (entry.contains("cam_model")) {
    check.Fail(key.Member("cam_model"), "BOP24 camera models are not supported; expected cam_K");
  } else {
    check.Fail(key.Member("cam_K"), "required key is missing");
  }
  ReadPositive(check, entry, key, "depth_scale", info.depth_scale);
  const bool has_r = entry.contains("cam_R_w2c");
  const bool has_t = entry.contains("cam_t_w2c");
  if (has_r != has_t) {
    check.Fail(key.Member(has_r ? "cam_t_w2c" : "cam_R_w2c"),
               "required key is missing (cam_R_w2c and cam_t_w2c come together)");
  } else if (has_r) {
    geometry::Rigid3d cam_from_world;
    if (ReadRotation(check, entry, key, "cam_R_w2c", cam_from_world.rotation) &&
        ReadTranslationMm(check, entry, key, "cam_t_w2c", cam_from_world.translation)) {
      info.cam_from_world = cam_from_world;
    }
  }
}

void ParseGtEntry(const JsonChecker& check, const json& entry, const KeyPath& key,
                  const std::map<int, BopModelInfo>& models, BopGroundTruth& gt) {
  if (!check.IsObject(entry, key)) return;
  if (check.IntMember(entry, key, "obj_id", gt.obj_id) && models.count(gt.obj_id) == 0) {
    check.Fail(
        key.Member("obj_id"),
        "unknown object id " + std::to_string(gt.obj_id) + " (models_info.json lists " + DescribeIds(models) + ")",
        StatusCode::kInvalidArgument);
  }
  ReadRotation(check, entry, key, "cam_R_m2c", gt.cam_from_obj.rotation);
  ReadTranslationMm(check, entry, key, "cam_t_m2c", gt.cam_from_obj.translation);
}

void ParseGtInfoEntry(const JsonChecker& check, const json& entry, const KeyPath& key, BopGtInfo& info) {
  if (!check.IsObject(entry, key)) return;
  for (auto [name, box] : {std::pair{"bbox_obj", &info.bbox_obj}, std::pair{"bbox_visib", &info.bbox_visib}}) {
    if (const json* value = check.Member(entry, key, name, true)) check.Ints(*value, key.Member(name), 4, box->data());
  }
  check.IntMember(entry, key, "px_count_all", info.px_count_all);
  check.IntMember(entry, key, "px_count_valid", info.px_count_valid);
  check.IntMember(entry, key, "px_count_visib", info.px_count_visib);
  check.NumberMember(entry, key, "visib_fract", info.visib_fract);
}

// The JSON of an optional scene file; nullopt when the file does not exist (no failure) or
// does not parse (a failure of the scene).
std::optional<json> Usable(std::optional<Checked<json>>& root, SceneData& scene) {
  if (!root) return std::nullopt;
  if (!root->ok()) {
    if (scene.failure) {
      scene.problems.push_back(root->problem());
    } else {
      scene.failure = root->problem();
    }
    return std::nullopt;
  }
  return std::move(root->value());
}

// For each image key of a per-image file (scene_gt.json, scene_gt_info.json; `root` is an
// object): the image's slot and its list, or a problem. Calls `parse(slot, list, key)` for every
// usable entry, and reports images of scene_camera.json that the file lacks.
template <typename Parse>
void ForEachImageList(const json& root, const JsonChecker& check, SceneData& scene, const char* file_name,
                      Parse parse) {
  std::vector<bool> seen(scene.images.size(), false);
  for (const auto& [name, list] : root.items()) {
    const KeyPath key = KeyPath::Quoted(name);
    const int im_id = ParseId(name);
    ImageSlot* slot = im_id >= 0 ? scene.Find(im_id) : nullptr;
    if (slot == nullptr) {
      check.Fail(key,
                 im_id < 0 ? "expected an image id (a non-negative integer) as the key"
                           : "image " + std::to_string(im_id) + " is not in scene_camera.json",
                 im_id < 0 ? StatusCode::kParseError : StatusCode::kNotFound);
      continue;
    }
    seen[static_cast<std::size_t>(slot - scene.images.data())] = true;
    const std::size_t before = scene.problems.size();
    if (check.IsArray(list, key)) parse(*slot, list, key);
    MarkImage(scene, *slot, before);
  }
  for (std::size_t i = 0; i < scene.images.size(); ++i) {
    if (seen[i]) continue;
    const std::size_t before = scene.problems.size();
    check.Fail(KeyPath::Quoted(std::to_string(scene.images[i].info.im_id)),
               std::string("the image of scene_camera.json has no entry in ") + file_name);
    MarkImage(scene, scene.images[i], before);
  }
}

// The parsed (or not) JSON files of a scene folder; nullopt for an optional file that is absent.
struct SceneJson {
  Checked<json> camera;
  std::optional<Checked<json>> gt;
  std::optional<Checked<json>> info;
};

SceneData ParseSceneJson(const fs::path& scene_path, SceneJson files, int scene_id, const BopCamera& camera,
                         const std::map<int, BopModelInfo>& models) {
  SceneData scene;
  const fs::path camera_path = scene_path / "scene_camera.json";
  Checked<json>& camera_root = files.camera;
  if (!camera_root.ok()) {
    scene.failure = camera_root.problem();
    return scene;
  }
  const std::optional<json> gt_root = Usable(files.gt, scene);
  const std::optional<json> info_root = Usable(files.info, scene);
  if (scene.failure) return scene;
  scene.has_ground_truth = gt_root.has_value();

  // A file that is not a JSON object is unusable as a whole, like one that does not parse.
  for (const auto& [path, root] : {std::pair<fs::path, const json*>{camera_path, &*camera_root},
                                   {scene_path / "scene_gt.json", gt_root ? &*gt_root : nullptr},
                                   {scene_path / "scene_gt_info.json", info_root ? &*info_root : nullptr}}) {
    if (root != nullptr && !root->is_object()) {
      scene.failure = FileProblem::At(StatusCode::kParseError, path.string(), 0, 0, "",
                                      "expected an object, got " + internal::DescribeJson(*root));
      return scene;
    }
  }
  const JsonChecker camera_check(camera_path.string(), scene.problems);
  for (const auto& [name, entry] : camera_root->items()) {
    const int im_id = ParseId(name);
    if (im_id < 0) {
      camera_check.Fail(KeyPath::Quoted(name), "expected an image id (a non-negative integer) as the key");
      continue;
    }
    ImageSlot slot;
    slot.info.scene_id = scene_id;
    slot.info.im_id = im_id;
    slot.info.camera.width = camera.intrinsics.width;
    slot.info.camera.height = camera.intrinsics.height;
    slot.info.has_ground_truth = scene.has_ground_truth;
    const std::size_t before = scene.problems.size();
    ParseCameraEntry(camera_check, entry, KeyPath::Quoted(name), slot.info);
    if (scene.problems.size() > before) slot.problem = before;
    scene.images.push_back(std::move(slot));
  }
  std::stable_sort(scene.images.begin(), scene.images.end(),
                   [](const ImageSlot& a, const ImageSlot& b) { return a.info.im_id < b.info.im_id; });
  // Two keys for one id ("1" and "01"): the first one counts.
  const auto duplicate = std::adjacent_find(scene.images.begin(), scene.images.end(),
                                            [](const auto& a, const auto& b) { return a.info.im_id == b.info.im_id; });
  if (duplicate != scene.images.end()) {
    camera_check.Fail(KeyPath::Quoted(std::to_string(duplicate->info.im_id)), "the image id appears twice");
    scene.images.erase(std::unique(scene.images.begin(), scene.images.end(),
                                   [](const auto& a, const auto& b) { return a.info.im_id == b.info.im_id; }),
                       scene.images.end());
  }

  if (gt_root) {
    const JsonChecker check((scene_path / "scene_gt.json").string(), scene.problems);
    ForEachImageList(*gt_root, check, scene, "scene_gt.json",
                     [&](ImageSlot& slot, const json& list, const KeyPath& key) {
                       slot.info.ground_truth.resize(list.size());
                       for (std::size_t i = 0; i < list.size(); ++i) {
                         ParseGtEntry(check, list[i], key.Index(i), models, slot.info.ground_truth[i]);
                       }
                     });
  }
  if (info_root) {
    const JsonChecker check((scene_path / "scene_gt_info.json").string(), scene.problems);
    ForEachImageList(*info_root, check, scene, "scene_gt_info.json",
                     [&](ImageSlot& slot, const json& list, const KeyPath& key) {
                       if (gt_root && list.size() != slot.info.ground_truth.size()) {
                         check.Fail(key, "expected " + std::to_string(slot.info.ground_truth.size()) +
                                             " entries (as in scene_gt.json), got " + std::to_string(list.size()));
                         return;
                       }
                       if (!gt_root) slot.info.ground_truth.resize(list.size());
                       for (std::size_t i = 0; i < list.size(); ++i) {
                         BopGtInfo gt_info;
                         const std::size_t before = scene.problems.size();
                         ParseGtInfoEntry(check, list[i], key.Index(i), gt_info);
                         if (scene.problems.size() == before) slot.info.ground_truth[i].info = gt_info;
                       }
                     });
  }
  return scene;
}

SceneData ParseScene(const fs::path& scene_path, int scene_id, const BopCamera& camera,
                     const std::map<int, BopModelInfo>& models) {
  const auto load_optional = [&scene_path](const char* name) -> std::optional<Checked<json>> {
    if (!Exists(scene_path / name)) return std::nullopt;
    return internal::LoadJsonFile(scene_path / name);
  };
  SceneJson files{internal::LoadJsonFile(scene_path / "scene_camera.json"), load_optional("scene_gt.json"),
                  load_optional("scene_gt_info.json")};
  return ParseSceneJson(scene_path, std::move(files), scene_id, camera, models);
}

// --- Images --------------------------------------------------------------------------------

using Names = std::span<const char* const>;
constexpr std::array<const char*, 2> kColorDirs = {"rgb", "gray"};
constexpr std::array<const char*, 4> kColorExts = {".png", ".jpg", ".jpeg", ".tif"};
constexpr std::array<const char*, 1> kDepthDirs = {"depth"};
constexpr std::array<const char*, 2> kDepthExts = {".png", ".tif"};

// The first existing SCENE/DIR/STEM.EXT over dirs × exts, or the first candidate (for messages).
std::pair<fs::path, bool> FindImage(const fs::path& scene_path, Names dirs, const std::string& stem, Names exts) {
  for (const char* dir : dirs) {
    for (const char* ext : exts) {
      fs::path path = scene_path / dir / (stem + ext);
      if (Exists(path)) return {path, true};
    }
  }
  return {scene_path / dirs.front() / (stem + exts.front()), false};
}

FileProblem ImageProblem(StatusCode code, const fs::path& path, std::string message) {
  return FileProblem::At(code, path.string(), 0, 0, "", std::move(message));
}

FileProblem MissingImage(const fs::path& path, const std::string& also) {
  return ImageProblem(StatusCode::kNotFound, path,
                      "image not found" + (also.empty() ? "" : " (also looked for " + also + ")"));
}

// No image of a frame may hold more pixels than this, whatever the camera says (an 8192×8192
// 16-bit image is 128 MiB decoded); checked on the header, before decoding.
constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 26;

// Decodes a whole image; callers check its header first (Impl::Load).
Checked<cv::Mat> ReadImage(const fs::path& path, int flags) {
  cv::Mat image;
  try {
    image = cv::imread(path.string(), flags);
  } catch (const cv::Exception& error) {
    return ImageProblem(StatusCode::kParseError, path, std::string("cannot decode the image: ") + error.what());
  }
  if (image.empty()) return ImageProblem(StatusCode::kParseError, path, "cannot decode the image");
  return image;
}

// The header read and checked (no wider or taller than the camera, no more than kMaxImagePixels),
// then the image decoded and its size checked against the header.
// With `expected` (another image of the same frame, named by expected_source), the header must
// give exactly that size, also checked before decoding.
Checked<cv::Mat> ReadImageWithinCamera(const fs::path& path, int flags, int camera_width, int camera_height,
                                       const std::string& camera_source,
                                       const std::optional<cv::Size>& expected = std::nullopt,
                                       const std::string& expected_source = "") {
  Checked<ImageHeader> header = internal::ReadImageHeader(path);
  if (!header.ok()) return header.problem();
  const std::string claimed = std::to_string(header->width) + "×" + std::to_string(header->height);
  if (header->width > camera_width || header->height > camera_height) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        std::string(header->format) + " header gives " + claimed + " pixels, larger than the camera's " +
                            std::to_string(camera_width) + "×" + std::to_string(camera_height) + " (" +
                            camera_source + "); not decoded");
  }
  if (static_cast<std::int64_t>(header->width) * header->height > kMaxImagePixels) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        std::string(header->format) + " header gives " + claimed + " pixels, more than the limit of " +
                            std::to_string(kMaxImagePixels) + "; not decoded");
  }
  if (expected && cv::Size(header->width, header->height) != *expected) {
    return ImageProblem(StatusCode::kInvalidArgument, path,
                        "image is " + claimed + ", but " + expected_source + " is " +
                            std::to_string(expected->width) + "×" + std::to_string(expected->height));
  }
  Checked<cv::Mat> image = ReadImage(path, flags);
  if (!image.ok()) return image;
  if (image->cols != header->width || image->rows != header->height) {
    return ImageProblem(StatusCode::kParseError, path,
                        "decoded image is " + std::to_string(image->cols) + "×" + std::to_string(image->rows) +
                            ", but its " + header->format + " header says " + claimed);
  }
  return image;
}

std::string DescribeType(const cv::Mat& image) {
  static constexpr const char* kDepths[] = {"8U", "8S", "16U", "16S", "32S", "32F", "64F", "16F"};
  return std::to_string(image.cols) + "×" + std::to_string(image.rows) + " " + kDepths[image.depth()] + "C" +
         std::to_string(image.channels());
}

}  // namespace

// --- BopDataset ------------------------------------------------------------------------------

struct BopDataset::Impl {
  fs::path root;
  BopDatasetOptions options;
  fs::path camera_path;
  BopCamera camera;
  fs::path models_path;
  std::map<int, BopModelInfo> models;
  std::vector<int> scene_ids;
  std::map<int, std::unique_ptr<SceneSlot>> scenes;
  // The models read so far (LoadCheckedModel), each read and checked once.
  mutable std::mutex models_mutex;
  mutable std::map<int, std::shared_ptr<const CheckedModel>> checked_models;

  // The parsed scene, or nullptr for an unknown scene id. Thread-safe; parses once.
  const SceneData* Scene(int scene_id) const {
    const auto it = scenes.find(scene_id);
    if (it == scenes.end()) return nullptr;
    SceneSlot& slot = *it->second;
    std::call_once(slot.parsed, [&] {
      // Nothing may escape: an exception leaving std::call_once unwinds through glibc's
      // pthread_once, and under memory pressure glibc cannot load the unwinder for its own frames
      // ("libgcc_s.so.1 must be installed for unwinding to work") and aborts. The message of an
      // out-of-memory failure is built before the parse, so the handler allocates nothing.
      const char* doing = "reading the scene's JSON files (scene_camera, scene_gt, scene_gt_info)";
      FileProblem out_of_memory = internal::OutOfMemory(slot.path.string(), doing);
      try {
        slot.data = ParseScene(slot.path, slot.scene_id, camera, models);
      } catch (const std::bad_alloc&) {
        slot.data.failure = std::move(out_of_memory);
      }
    });
    return &slot.data;
  }
  FileProblem UnknownScene(int scene_id) const {
    return FileProblem::At(StatusCode::kNotFound, (root / options.split).string(), 0, 0, "",
                           "no scene " + BopId(scene_id) + " in this split");
  }
  Checked<const ImageSlot*> Image(int scene_id, int im_id) const;
  Checked<BopFrame> Load(int scene_id, const ImageSlot& slot, const BopFrameOptions& options) const;
};

BopDataset::BopDataset(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BopDataset::BopDataset(BopDataset&&) noexcept = default;
BopDataset& BopDataset::operator=(BopDataset&&) noexcept = default;
BopDataset::~BopDataset() = default;

namespace {

// Reads the dataset-level files into `impl`; every problem goes to `problems` (Open stops at
// the first, ValidateDataset reports them all).
void OpenInto(BopDataset::Impl& impl, std::vector<FileProblem>& problems);

}  // namespace

util::Result<BopDataset> BopDataset::Open(const fs::path& root, const BopDatasetOptions& options) {
  const auto read = [&]() -> util::Result<BopDataset> {
    auto impl = std::make_unique<Impl>();
    impl->root = root;
    impl->options = options;
    // A dataset a posevote writer did not finish (its posevote_dataset.json says so) is refused.
    PV_RETURN_IF_ERROR(CheckDatasetComplete(root));
    std::vector<FileProblem> problems;
    OpenInto(*impl, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return BopDataset(std::move(impl));
  };
  return internal::CatchOutOfMemory(root.string(), "reading the dataset's camera and models_info files", read);
}

namespace {

void OpenInto(BopDataset::Impl& impl, std::vector<FileProblem>& problems) {
  const fs::path& root = impl.root;
  std::error_code ec;
  if (!fs::is_directory(root, ec)) {
    problems.push_back(FileProblem::At(StatusCode::kNotFound, root.string(), 0, 0, "", "dataset folder not found"));
    return;
  }
  const fs::path split_path = root / impl.options.split;
  if (!fs::is_directory(split_path, ec)) {
    std::vector<std::string> splits;
    for (const fs::directory_entry& entry : fs::directory_iterator(root, ec)) {
      const std::string name = entry.path().filename().string();
      if (entry.is_directory(ec) && !util::StartsWith(name, "models") && !util::StartsWith(name, ".")) {
        splits.push_back(name);
      }
    }
    std::sort(splits.begin(), splits.end());
    problems.push_back(FileProblem::At(StatusCode::kNotFound, split_path.string(), 0, 0, "",
                                       "split folder not found (folders here: " +
                                           (splits.empty() ? std::string("none") : util::Join(splits, ", ")) + ")"));
    return;
  }
  Checked<fs::path> camera_path = ChooseCameraFile(root, impl.options);
  if (!camera_path.ok()) {
    problems.push_back(camera_path.problem());
  } else {
    impl.camera_path = *camera_path;
    Checked<json> camera_root = internal::LoadJsonFile(impl.camera_path);
    if (!camera_root.ok()) {
      problems.push_back(camera_root.problem());
    } else {
      ParseCamera(*camera_root, JsonChecker(impl.camera_path.string(), problems), impl.camera);
    }
  }
  impl.models_path = root / impl.options.models_dir;
  const fs::path info_path = impl.models_path / "models_info.json";
  Checked<json> info_root = internal::LoadJsonFile(info_path);
  if (!info_root.ok()) {
    problems.push_back(info_root.problem());
  } else {
    ParseModelsInfo(*info_root, JsonChecker(info_path.string(), problems), impl.models, problems);
  }
  impl.scene_ids = ListIdFolders(split_path);
  for (const int scene_id : impl.scene_ids) {
    auto slot = std::make_unique<SceneSlot>();
    slot->scene_id = scene_id;
    slot->path = split_path / BopId(scene_id);
    impl.scenes.emplace(scene_id, std::move(slot));
  }
}

}  // namespace

const fs::path& BopDataset::root() const { return impl_->root; }
fs::path BopDataset::split_path() const { return impl_->root / impl_->options.split; }
const BopDatasetOptions& BopDataset::options() const { return impl_->options; }
const BopCamera& BopDataset::camera() const { return impl_->camera; }
fs::path BopDataset::camera_path() const { return impl_->camera_path; }
const std::map<int, BopModelInfo>& BopDataset::model_infos() const { return impl_->models; }
fs::path BopDataset::ModelPath(int obj_id) const { return impl_->models_path / ("obj_" + BopId(obj_id) + ".ply"); }
const std::vector<int>& BopDataset::scene_ids() const { return impl_->scene_ids; }
fs::path BopDataset::ScenePath(int scene_id) const { return split_path() / BopId(scene_id); }

util::Result<CheckedModel> BopDataset::LoadCheckedModel(int obj_id) const {
  const auto info = impl_->models.find(obj_id);
  if (info == impl_->models.end()) {
    return util::NotFound((impl_->models_path / "models_info.json").string() + ": no object " + std::to_string(obj_id) +
                          " (it lists " + DescribeIds(impl_->models) + ")");
  }
  // Read under the lock: a second caller waits for the first read instead of reading again.
  const std::lock_guard<std::mutex> lock(impl_->models_mutex);
  std::shared_ptr<const CheckedModel>& cached = impl_->checked_models[obj_id];
  if (cached == nullptr) {
    util::Result<CheckedModel> read = ReadDatasetModel(ModelPath(obj_id), info->second);
    if (!read.ok()) {
      impl_->checked_models.erase(obj_id);
      return read.status();
    }
    cached = std::make_shared<const CheckedModel>(std::move(read).value());
  }
  return *cached;
}

util::Result<MeshData> BopDataset::LoadModel(int obj_id) const {
  util::Result<CheckedModel> checked = LoadCheckedModel(obj_id);
  if (!checked.ok()) return checked.status();
  return std::move(checked).value().mesh;
}

util::Result<std::vector<int>> BopDataset::ImageIds(int scene_id) const {
  const SceneData* scene = impl_->Scene(scene_id);
  if (scene == nullptr) return impl_->UnknownScene(scene_id).ToStatus();
  if (scene->failure) return scene->failure->ToStatus();
  std::vector<int> ids;
  ids.reserve(scene->images.size());
  for (const ImageSlot& slot : scene->images) ids.push_back(slot.info.im_id);
  return ids;
}

Checked<const ImageSlot*> BopDataset::Impl::Image(int scene_id, int im_id) const {
  const SceneData* scene = Scene(scene_id);
  if (scene == nullptr) return UnknownScene(scene_id);
  if (scene->failure) return *scene->failure;
  const ImageSlot* slot = scene->Find(im_id);
  if (slot == nullptr) {
    return FileProblem::At(StatusCode::kNotFound, (root / options.split / BopId(scene_id) / "scene_camera.json").string(),
                           0, 0, "\"" + std::to_string(im_id) + "\"", "no such image in this scene");
  }
  if (slot->problem) return scene->problems[*slot->problem];
  return slot;
}

util::Result<BopImageInfo> BopDataset::ImageInfo(int scene_id, int im_id) const {
  Checked<const ImageSlot*> slot = impl_->Image(scene_id, im_id);
  if (!slot.ok()) return slot.status();
  return (*slot)->info;
}

Checked<BopFrame> BopDataset::Impl::Load(int scene_id, const ImageSlot& slot,
                                         const BopFrameOptions& frame_options) const {
  const fs::path scene_path = root / options.split / BopId(scene_id);
  const std::string stem = BopId(slot.info.im_id);
  BopFrame frame;
  frame.info = slot.info;
  // The size of the first image read; every further image must match it. Sizes are checked on
  // each file's header, before cv::imread allocates and decodes it.
  std::optional<cv::Size> size;
  std::string size_source;
  const geometry::CameraIntrinsics& camera = slot.info.camera;
  const auto read = [&](const fs::path& path, int flags) -> Checked<cv::Mat> {
    Checked<cv::Mat> image =
        ReadImageWithinCamera(path, flags, camera.width, camera.height, camera_path.string(), size, size_source);
    if (!image.ok()) return image;
    if (!size) {
      size = image->size();
      size_source = path.string();
    }
    return image;
  };
  if (frame_options.rgb) {
    const auto [path, found] = FindImage(scene_path, kColorDirs, stem, kColorExts);
    if (!found) return MissingImage(path, ".jpg, .jpeg, .tif and gray/");
    frame.gray = path.parent_path().filename() == "gray";
    Checked<cv::Mat> image = read(path, frame.gray ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
    if (!image.ok()) return image.problem();
    cv::cvtColor(*image, frame.rgb, frame.gray ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
  }
  if (frame_options.depth) {
    const auto [path, found] = FindImage(scene_path, kDepthDirs, stem, kDepthExts);
    if (!found) return MissingImage(path, ".tif");
    Checked<cv::Mat> image = read(path, cv::IMREAD_UNCHANGED);
    if (!image.ok()) return image.problem();
    if (image->type() != CV_16UC1) {
      return ImageProblem(StatusCode::kInvalidArgument, path,
                          "a depth image must be 16-bit single-channel, got " + DescribeType(*image));
    }
    frame.depth = DepthToMetres(*image, slot.info.depth_scale);
  }
  for (auto [wanted, dir, masks] : {std::tuple{frame_options.masks, "mask", &frame.masks},
                                    std::tuple{frame_options.masks_visib, "mask_visib", &frame.masks_visib}}) {
    if (!wanted) continue;
    for (std::size_t g = 0; g < slot.info.ground_truth.size(); ++g) {
      const fs::path path = scene_path / dir / (stem + "_" + BopId(static_cast<int>(g)) + ".png");
      if (!Exists(path)) return MissingImage(path, "");
      Checked<cv::Mat> image = read(path, cv::IMREAD_GRAYSCALE);
      if (!image.ok()) return image.problem();
      masks->push_back(*image > 0);  // 255 inside, 0 outside
    }
  }
  if (size) {
    frame.info.camera.width = size->width;
    frame.info.camera.height = size->height;
  }
  return frame;
}

util::Result<BopFrame> BopDataset::LoadFrame(int scene_id, int im_id, const BopFrameOptions& options) const {
  Checked<const ImageSlot*> slot = impl_->Image(scene_id, im_id);
  if (!slot.ok()) return slot.status();
  Checked<BopFrame> frame = impl_->Load(scene_id, **slot, options);
  if (!frame.ok()) return frame.status();
  return std::move(frame.value());
}

util::Diagnostics BopDataset::SceneDiagnostics(int scene_id) const {
  util::Diagnostics diagnostics;
  const SceneData* scene = impl_->Scene(scene_id);
  if (scene == nullptr) {
    impl_->UnknownScene(scene_id).AddTo(diagnostics);
    return diagnostics;
  }
  if (scene->failure) scene->failure->AddTo(diagnostics);
  for (const FileProblem& problem : scene->problems) problem.AddTo(diagnostics);
  return diagnostics;
}

util::Result<std::vector<BopTarget>> BopDataset::LoadTargets(const std::string& file_name) const {
  return ReadBopTargets(impl_->root / file_name);
}

namespace {

// Every problem of a targets file's JSON; the targets that parsed.
std::vector<BopTarget> ParseTargetsJson(Checked<json> root, const std::string& file,
                                        std::vector<FileProblem>& problems) {
  std::vector<BopTarget> targets;
  if (!root.ok()) {
    problems.push_back(root.problem());
    return targets;
  }
  const JsonChecker check(file, problems);
  const KeyPath top;
  if (!check.IsArray(*root, top)) return targets;
  for (std::size_t i = 0; i < root->size(); ++i) {
    const json& entry = (*root)[i];
    const KeyPath key = top.Index(i);
    const std::size_t before = problems.size();
    BopTarget target;
    check.IntMember(entry, key, "scene_id", target.scene_id);
    check.IntMember(entry, key, "im_id", target.im_id);
    if (entry.is_object() && (entry.contains("obj_id") || entry.contains("inst_count"))) {
      check.IntMember(entry, key, "obj_id", target.obj_id);
      check.IntMember(entry, key, "inst_count", target.inst_count);
    }
    if (problems.size() == before) targets.push_back(target);
  }
  return targets;
}

std::vector<BopTarget> ParseTargets(const fs::path& path, std::vector<FileProblem>& problems) {
  return ParseTargetsJson(internal::LoadJsonFile(path), path.string(), problems);
}

}  // namespace

util::Result<std::vector<BopTarget>> ReadBopTargets(const fs::path& path) {
  const auto read = [&]() -> util::Result<std::vector<BopTarget>> {
    std::vector<FileProblem> problems;
    std::vector<BopTarget> targets = ParseTargets(path, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return targets;
  };
  return internal::CatchOutOfMemory(path.string(), "reading the targets", read);
}

// --- Parsing from text, and the single-file readers -------------------------------------------

namespace {

util::Result<BopCamera> CameraFromJson(Checked<json> root, const std::string& file) {
  if (!root.ok()) return root.status();
  const auto read = [&]() -> util::Result<BopCamera> {
    std::vector<FileProblem> problems;
    BopCamera camera;
    ParseCamera(*root, JsonChecker(file, problems), camera);
    if (!problems.empty()) return problems.front().ToStatus();
    return camera;
  };
  return internal::CatchOutOfMemory(file, "reading the camera", read);
}

util::Result<std::map<int, BopModelInfo>> ModelsInfoFromJson(Checked<json> root, const std::string& file) {
  if (!root.ok()) return root.status();
  const auto read = [&]() -> util::Result<std::map<int, BopModelInfo>> {
    std::vector<FileProblem> problems;
    std::map<int, BopModelInfo> models;
    ParseModelsInfo(*root, JsonChecker(file, problems), models, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return models;
  };
  return internal::CatchOutOfMemory(file, "reading the models", read);
}

}  // namespace

util::Result<BopCamera> ParseBopCamera(std::string_view text, const std::string& file) {
  return CameraFromJson(internal::ParseJsonText(text, file), file);
}

util::Result<BopCamera> ReadBopCamera(const fs::path& path) {
  return CameraFromJson(internal::LoadJsonFile(path), path.string());
}

util::Result<std::map<int, BopModelInfo>> ParseBopModelsInfo(std::string_view text, const std::string& file) {
  return ModelsInfoFromJson(internal::ParseJsonText(text, file), file);
}

util::Result<std::map<int, BopModelInfo>> ReadBopModelsInfo(const fs::path& path) {
  return ModelsInfoFromJson(internal::LoadJsonFile(path), path.string());
}

util::Result<cv::Mat> ReadCameraImage(const std::filesystem::path& path, int imread_flags, int camera_width,
                                      int camera_height, const std::string& camera_source) {
  Checked<cv::Mat> image = ReadImageWithinCamera(path, imread_flags, camera_width, camera_height, camera_source);
  if (!image.ok()) return image.status();
  return std::move(image.value());
}

cv::Mat DepthToMetres(const cv::Mat& depth_png, double depth_scale_mm) {
  PV_CHECK(depth_png.type() == CV_16UC1);
  // depth [m] = png value · depth_scale [mm per unit] / 1000.
  const double metres_per_unit = depth_scale_mm / 1000.0;
  cv::Mat depth(depth_png.size(), CV_32FC1);
  for (int r = 0; r < depth_png.rows; ++r) {
    const std::uint16_t* in = depth_png.ptr<std::uint16_t>(r);
    float* out = depth.ptr<float>(r);
    for (int c = 0; c < depth_png.cols; ++c) out[c] = static_cast<float>(in[c] * metres_per_unit);
  }
  return depth;
}

util::Result<std::vector<BopTarget>> ParseBopTargets(std::string_view text, const std::string& file) {
  const auto read = [&]() -> util::Result<std::vector<BopTarget>> {
    std::vector<FileProblem> problems;
    std::vector<BopTarget> targets = ParseTargetsJson(internal::ParseJsonText(text, file), file, problems);
    if (!problems.empty()) return problems.front().ToStatus();
    return targets;
  };
  return internal::CatchOutOfMemory(file, "reading the targets", read);
}

util::Result<std::vector<BopImageInfo>> ParseBopScene(const BopSceneText& text, int scene_id, const BopCamera& camera,
                                                      const std::map<int, BopModelInfo>& models) {
  const auto parse_optional = [&text](const std::optional<std::string>& bytes,
                                      const char* name) -> std::optional<Checked<json>> {
    if (!bytes) return std::nullopt;
    return internal::ParseJsonText(*bytes, (text.folder / name).string());
  };
  SceneJson files{internal::ParseJsonText(text.scene_camera, (text.folder / "scene_camera.json").string()),
                  parse_optional(text.scene_gt, "scene_gt.json"),
                  parse_optional(text.scene_gt_info, "scene_gt_info.json")};
  const SceneData scene = ParseSceneJson(text.folder, std::move(files), scene_id, camera, models);
  if (scene.failure) return scene.failure->ToStatus();
  if (!scene.problems.empty()) return scene.problems.front().ToStatus();
  std::vector<BopImageInfo> images;
  images.reserve(scene.images.size());
  for (const ImageSlot& slot : scene.images) images.push_back(slot.info);
  return images;
}

util::Result<std::vector<BopImageInfo>> ReadBopScene(const fs::path& folder, int scene_id, const BopCamera& camera,
                                                     const std::map<int, BopModelInfo>& models) {
  BopSceneText text;
  text.folder = folder;
  Checked<std::string> scene_camera = internal::ReadFileBytes(folder / "scene_camera.json");
  if (!scene_camera.ok()) return scene_camera.status();
  text.scene_camera = std::move(*scene_camera);
  for (auto [name, slot] : {std::pair{"scene_gt.json", &text.scene_gt}, std::pair{"scene_gt_info.json", &text.scene_gt_info}}) {
    if (!Exists(folder / name)) continue;
    Checked<std::string> bytes = internal::ReadFileBytes(folder / name);
    if (!bytes.ok()) return bytes.status();
    *slot = std::move(*bytes);
  }
  return ParseBopScene(text, scene_id, camera, models);
}

// --- Validation ------------------------------------------------------------------------------

namespace {

void ValidateImages(const BopDataset::Impl& impl, int scene_id, const SceneData& scene,
                    const BopValidateOptions& options, util::Diagnostics& diagnostics) {
  const fs::path scene_path = impl.root / impl.options.split / BopId(scene_id);
  for (const ImageSlot& slot : scene.images) {
    if (slot.problem) continue;  // already reported with the scene's problems
    if (options.decode_images) {
      const BopFrameOptions frame_options{true, true, options.check_masks, options.check_masks};
      Checked<BopFrame> frame = impl.Load(scene_id, slot, frame_options);
      if (!frame.ok()) frame.problem().AddTo(diagnostics);
      continue;
    }
    if (!options.check_image_files) continue;
    const std::string stem = BopId(slot.info.im_id);
    if (const auto [path, found] = FindImage(scene_path, kColorDirs, stem, kColorExts); !found) {
      MissingImage(path, ".jpg, .jpeg, .tif and gray/").AddTo(diagnostics);
    }
    if (const auto [path, found] = FindImage(scene_path, kDepthDirs, stem, kDepthExts); !found) {
      MissingImage(path, ".tif").AddTo(diagnostics);
    }
    for (std::size_t g = 0; options.check_masks && g < slot.info.ground_truth.size(); ++g) {
      for (const char* dir : {"mask", "mask_visib"}) {
        const fs::path path = scene_path / dir / (stem + "_" + BopId(static_cast<int>(g)) + ".png");
        if (!Exists(path)) MissingImage(path, "").AddTo(diagnostics);
      }
    }
  }
}

void ValidateTargets(const BopDataset::Impl& impl, util::Diagnostics& diagnostics) {
  const fs::path path = impl.root / "test_targets_bop19.json";
  if (!Exists(path)) return;
  std::vector<FileProblem> problems;
  const std::vector<BopTarget> targets = ParseTargets(path, problems);
  const JsonChecker check(path.string(), problems);
  const KeyPath top;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const BopTarget& t = targets[i];
    const KeyPath key = top.Index(i);
    if (impl.models.count(t.obj_id) == 0) {
      check.Fail(key.Member("obj_id"), "unknown object id " + std::to_string(t.obj_id), StatusCode::kInvalidArgument);
    }
    // Unknown scenes and images are problems of this file; broken ones are reported with their scene.
    const SceneData* scene = impl.Scene(t.scene_id);
    if (scene != nullptr && scene->failure) continue;
    const ImageSlot* slot = scene == nullptr ? nullptr : scene->Find(t.im_id);
    if (slot == nullptr) {
      check.Fail(key,
                 "scene " + std::to_string(t.scene_id) + " image " + std::to_string(t.im_id) +
                     " is not in the split '" + impl.options.split + "'",
                 StatusCode::kNotFound);
      continue;
    }
    if (slot->problem) continue;
    const BopImageInfo& info = slot->info;
    const auto instances = std::count_if(info.ground_truth.begin(), info.ground_truth.end(),
                                         [&t](const BopGroundTruth& gt) { return gt.obj_id == t.obj_id; });
    if (info.has_ground_truth && t.inst_count > instances) {
      check.Fail(key.Member("inst_count"),
                 std::to_string(t.inst_count) + " instances, but scene_gt.json has " + std::to_string(instances) +
                     " of object " + std::to_string(t.obj_id) + " in that image",
                 StatusCode::kInvalidArgument);
    }
  }
  for (const FileProblem& problem : problems) problem.AddTo(diagnostics);
}

}  // namespace

util::Diagnostics ValidateDataset(const BopDataset& dataset, const BopValidateOptions& options) {
  util::Diagnostics diagnostics;
  const BopDataset::Impl& impl = *dataset.impl_;
  for (const int scene_id : impl.scene_ids) {
    diagnostics.Append(dataset.SceneDiagnostics(scene_id));
    const SceneData& scene = *impl.Scene(scene_id);
    if (scene.failure) continue;
    if (!scene.has_ground_truth) {
      diagnostics.Warning({(dataset.ScenePath(scene_id) / "scene_gt.json").string()}, "",
                          "no ground truth: the file does not exist");
    }
    ValidateImages(impl, scene_id, scene, options, diagnostics);
  }
  for (const auto& [obj_id, info] : impl.models) {
    const fs::path path = dataset.ModelPath(obj_id);
    if (options.load_models) {
      Checked<MeshData> mesh = internal::ReadPlyChecked(path, {kMetresPerMillimetre, true});
      if (!mesh.ok()) mesh.problem().AddTo(diagnostics);
    } else if (!Exists(path)) {
      ImageProblem(StatusCode::kNotFound, path, "model file not found").AddTo(diagnostics);
    }
  }
  if (options.check_targets) ValidateTargets(impl, diagnostics);
  return diagnostics;
}

util::Diagnostics ValidateDataset(const fs::path& root, const BopDatasetOptions& dataset_options,
                                  const BopValidateOptions& options) {
  auto impl = std::make_unique<BopDataset::Impl>();
  impl->root = root;
  impl->options = dataset_options;
  std::vector<FileProblem> problems;
  OpenInto(*impl, problems);
  util::Diagnostics diagnostics;
  for (const FileProblem& problem : problems) problem.AddTo(diagnostics);
  if (!problems.empty()) return diagnostics;
  diagnostics.Append(ValidateDataset(BopDataset(std::move(impl)), options));
  return diagnostics;
}

}  // namespace posevote::io
