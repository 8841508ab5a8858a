#include <algorithm>
#include <system_error>

#include "posevote/eval/bop_errors.h"
#include "posevote/geometry/keypoints.h"

#include "posevote/pipeline/dataset.h"

namespace posevote::pipeline {

Frame ToFrame(const io::BopFrame& bop_frame) {
  const io::BopImageInfo& info = bop_frame.info;
  Frame frame;
  frame.rgb = bop_frame.rgb;
  frame.depth = bop_frame.depth;
  frame.camera = info.camera;
  frame.frame_id = io::BopId(info.scene_id) + "/" + io::BopId(info.im_id);
  frame.scene_id = info.scene_id;
  frame.im_id = info.im_id;
  for (const io::BopGroundTruth& gt : info.ground_truth) frame.ground_truth.push_back({gt.obj_id, gt.cam_from_obj});
  if (!bop_frame.masks_visib.empty() && bop_frame.masks_visib.size() == info.ground_truth.size()) {
    frame.label_map = cv::Mat::zeros(bop_frame.masks_visib[0].size(), CV_32SC1);
    frame.instance_map = cv::Mat::zeros(bop_frame.masks_visib[0].size(), CV_32SC1);
    for (std::size_t g = 0; g < bop_frame.masks_visib.size(); ++g) {
      frame.label_map.setTo(info.ground_truth[g].obj_id, bop_frame.masks_visib[g]);
      frame.instance_map.setTo(static_cast<int>(g) + 1, bop_frame.masks_visib[g]);
    }
  }
  return frame;
}

util::Result<ObjectModel> ToObjectModel(const io::MeshData& mesh, const io::BopModelInfo& info,
                                        const io::KeypointSet* keypoints) {
  if (mesh.vertices.rows() == 0) {
    return util::InvalidArgument("object " + std::to_string(info.obj_id) + ": the mesh has no vertices");
  }
  if (keypoints != nullptr && keypoints->obj_id != info.obj_id) {
    return util::InvalidArgument("keypoints of object " + std::to_string(keypoints->obj_id) + " given for object " +
                                 std::to_string(info.obj_id));
  }
  ObjectModel model;
  model.obj_id = info.obj_id;
  model.name = "obj_" + io::BopId(info.obj_id);
  model.vertices = mesh.vertices;
  model.faces = mesh.faces;
  model.diameter = info.diameter_m;
  model.symmetric = info.symmetric();
  if (info.symmetric()) model.symmetries = eval::SymmetryTransformations(info);
  model.center = keypoints != nullptr ? keypoints->center : info.BoxCenter();
  if (keypoints != nullptr) model.keypoints = keypoints->keypoints;
  model.radius = (mesh.vertices.cast<double>().rowwise() - model.center.transpose()).rowwise().norm().maxCoeff();
  return model;
}

util::Result<ObjectSet> LoadObjectModels(const std::filesystem::path& models_dir, int num_keypoints,
                                         std::vector<io::ModelReport>* reports) {
  namespace fs = std::filesystem;
  auto infos = io::ReadBopModelsInfo(models_dir / "models_info.json");
  if (!infos.ok()) return infos.status();
  ObjectSet objects;
  for (const auto& [obj_id, info] : infos.value()) {
    const std::string stem = "obj_" + io::BopId(obj_id);
    const fs::path model_path = models_dir / (stem + ".ply");
    util::Result<io::CheckedModel> checked = io::ReadDatasetModel(model_path, info);
    if (!checked.ok()) return checked.status();
    if (reports != nullptr) reports->push_back(checked->report);
    const io::MeshData& mesh = checked->mesh;
    const fs::path kp_path = models_dir / (stem + "_keypoints.json");
    io::KeypointSet keypoints;
    std::error_code ec;
    if (fs::exists(kp_path, ec)) {
      auto read = io::ReadKeypointsJson(kp_path);
      if (!read.ok()) return read.status();
      keypoints = std::move(read).value();
      if (keypoints.keypoints.rows() != num_keypoints) {
        return util::InvalidArgument(kp_path.string() + ": keypoints: expected " + std::to_string(num_keypoints) +
                                     " keypoints (the network's), got " + std::to_string(keypoints.keypoints.rows()));
      }
    } else {
      auto fps = geometry::SelectKeypoints(mesh.vertices, num_keypoints);
      if (!fps.ok()) return util::InvalidArgument(model_path.string() + ": " + fps.status().message());
      keypoints.obj_id = obj_id;
      keypoints.keypoints = std::move(fps).value();
      keypoints.center = info.BoxCenter();
      keypoints.method = "fps";
      keypoints.first = "center";
    }
    auto model = ToObjectModel(mesh, info, &keypoints);
    if (!model.ok()) return util::Status(model.status().code(), model_path.string() + ": " + model.status().message());
    objects.emplace(obj_id, std::move(model).value());
  }
  return objects;
}

}  // namespace posevote::pipeline

namespace posevote::pipeline {

util::Result<SplitSource> SplitSource::Open(const std::filesystem::path& root, const Options& options) {
  io::BopDatasetOptions dataset_options;
  dataset_options.split = options.split;
  dataset_options.camera_file = options.camera_file;
  auto opened = io::BopDataset::Open(root, dataset_options);
  if (!opened.ok()) return opened.status();
  SplitSource source;
  source.root_ = root;
  auto dataset = std::make_shared<io::BopDataset>(std::move(opened).value());
  for (int scene : dataset->scene_ids()) {
    auto ids = dataset->ImageIds(scene);
    if (!ids.ok()) return ids.status();
    for (int im : ids.value()) source.images_.emplace_back(scene, im);
  }
  if (source.images_.empty()) return util::NotFound(dataset->split_path().string() + ": the split has no images");
  if (options.max_frames > 0 && source.images_.size() > static_cast<std::size_t>(options.max_frames)) {
    source.images_.resize(static_cast<std::size_t>(options.max_frames));
  }
  auto objects = LoadObjectModels(root / options.models_dir, options.num_keypoints, &source.model_reports_);
  if (!objects.ok()) return objects.status();
  source.objects_ = std::move(objects).value();
  source.dataset_ = std::move(dataset);
  return source;
}

util::Result<SplitSource> SplitSource::Open(const std::filesystem::path& root, const std::string& split,
                                            int num_keypoints) {
  Options options;
  options.split = split;
  options.num_keypoints = num_keypoints;
  return Open(root, options);
}

SplitSource SplitSource::FromFrames(std::vector<Frame> frames, ObjectSet objects) {
  SplitSource source;
  source.end_ = frames.size();
  source.frames_ = std::make_shared<const std::vector<Frame>>(std::move(frames));
  source.objects_ = std::move(objects);
  return source;
}

util::Result<Frame> SplitSource::LoadFrame(std::size_t index) const {
  PV_CHECK(index < size());
  if (frames_) return (*frames_)[begin_ + index];
  io::BopFrameOptions options;
  options.masks_visib = true;  // the label map (predictor/oracle and the trainer read it)
  auto frame = dataset_->LoadFrame(images_[index].first, images_[index].second, options);
  if (!frame.ok()) return frame.status();
  Frame out = ToFrame(frame.value());
  out.scene_dir = dataset_->ScenePath(images_[index].first);
  return out;
}

std::pair<int, int> SplitSource::image(std::size_t index) const {
  PV_CHECK(index < size());
  if (frames_) return {0, static_cast<int>(begin_ + index)};
  return images_[index];
}

SplitSource SplitSource::Slice(std::size_t begin, std::size_t end) const {
  SplitSource s;
  s.dataset_ = dataset_;
  s.root_ = root_;
  s.objects_ = objects_;
  s.model_reports_ = model_reports_;
  end = std::min(end, size());
  begin = std::min(begin, end);
  if (frames_) {
    s.frames_ = frames_;
    s.begin_ = begin_ + begin;
    s.end_ = begin_ + end;
    return s;
  }
  s.images_.assign(images_.begin() + static_cast<std::ptrdiff_t>(begin), images_.begin() + static_cast<std::ptrdiff_t>(end));
  return s;
}

}  // namespace posevote::pipeline
