// BOP scene files: scene_camera.json, scene_gt.json and scene_gt_info.json of one scene folder,
// parsed into its images' cameras and ground truth with every problem kept (io/bop.h).
#include "posevote/io/bop.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string_view>
#include <utility>

#include "bop_internal.h"
#include "json_file.h"
#include "text_file.h"

namespace posevote::io {

using bop_internal::DescribeIds;
using bop_internal::Exists;
using bop_internal::ImageSlot;
using bop_internal::ParseId;
using bop_internal::ParseScene;
using bop_internal::ParseSceneJson;
using bop_internal::ReadCamK;
using bop_internal::ReadPositive;
using bop_internal::ReadRotation;
using bop_internal::ReadTranslationMm;
using bop_internal::SceneData;
using bop_internal::SceneJson;

namespace {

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

}  // namespace

namespace bop_internal {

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

}  // namespace bop_internal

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

}  // namespace posevote::io
