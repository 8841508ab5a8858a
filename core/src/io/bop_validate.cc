// ValidateDataset: every problem of a BOP dataset's files, images and models at once, as
// diagnostics, instead of the first one when it is used (io/bop.h).
#include "posevote/io/bop.h"

#include <nlohmann/json.hpp>
#include <system_error>

#include "bop_internal.h"
#include "image_header.h"
#include "json_file.h"
#include "ply_internal.h"

namespace posevote::io {

using bop_internal::Exists;
using bop_internal::FindImage;
using bop_internal::ImageProblem;
using bop_internal::ImageSlot;
using bop_internal::MissingImage;
using bop_internal::OpenInto;
using bop_internal::ParseTargets;
using bop_internal::SceneData;
using bop_internal::kColorDirs;
using bop_internal::kColorExts;
using bop_internal::kDepthDirs;
using bop_internal::kDepthExts;
using bop_internal::kMetresPerMillimetre;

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
