// BOP datasets: the folder layout, the dataset-level files at Open, scene JSON files parsed lazily
// once per scene, images read on demand. See io/bop.h for the contract; the files each kind of
// BOP file is parsed in are named in bop_internal.h.
#include "posevote/io/bop.h"

#include <algorithm>
#include <cstdint>
#include <mutex>
#include <new>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <system_error>
#include <utility>

#include "bop_internal.h"
#include "json_file.h"
#include "ply_internal.h"
#include "posevote/io/dataset_record.h"
#include "posevote/io/model_check.h"
#include "posevote/util/check.h"
#include "posevote/util/strings.h"

namespace posevote::io {

using bop_internal::DescribeIds;
using bop_internal::DescribeType;
using bop_internal::Exists;
using bop_internal::FindImage;
using bop_internal::ImageProblem;
using bop_internal::ImageSlot;
using bop_internal::MissingImage;
using bop_internal::OpenInto;
using bop_internal::ParseCamera;
using bop_internal::ParseId;
using bop_internal::ParseModelsInfo;
using bop_internal::ReadImageWithinCamera;
using bop_internal::SceneData;
using bop_internal::SceneSlot;
using bop_internal::kColorDirs;
using bop_internal::kColorExts;
using bop_internal::kDepthDirs;
using bop_internal::kDepthExts;

namespace {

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

BopDataset::BopDataset(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BopDataset::BopDataset(BopDataset&&) noexcept = default;
BopDataset& BopDataset::operator=(BopDataset&&) noexcept = default;
BopDataset::~BopDataset() = default;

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

namespace bop_internal {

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

}  // namespace bop_internal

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

}  // namespace posevote::io
