#include <system_error>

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
  for (const io::BopGroundTruth& gt : info.ground_truth) frame.ground_truth.push_back({gt.obj_id, gt.cam_from_obj});
  if (!bop_frame.masks_visib.empty() && bop_frame.masks_visib.size() == info.ground_truth.size()) {
    frame.label_map = cv::Mat::zeros(bop_frame.masks_visib[0].size(), CV_32SC1);
    for (std::size_t g = 0; g < bop_frame.masks_visib.size(); ++g) {
      frame.label_map.setTo(info.ground_truth[g].obj_id, bop_frame.masks_visib[g]);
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
  model.center = keypoints != nullptr ? keypoints->center : info.BoxCenter();
  if (keypoints != nullptr) model.keypoints = keypoints->keypoints;
  model.radius = (mesh.vertices.cast<double>().rowwise() - model.center.transpose()).rowwise().norm().maxCoeff();
  return model;
}

util::Result<ObjectSet> LoadObjectModels(const std::filesystem::path& models_dir, int num_keypoints) {
  namespace fs = std::filesystem;
  auto infos = io::ReadBopModelsInfo(models_dir / "models_info.json");
  if (!infos.ok()) return infos.status();
  ObjectSet objects;
  for (const auto& [obj_id, info] : infos.value()) {
    const std::string stem = "obj_" + io::BopId(obj_id);
    const fs::path model_path = models_dir / (stem + ".ply");
    auto mesh = io::ReadPly(model_path, {0.001, true});
    if (!mesh.ok()) return mesh.status();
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
      auto fps = geometry::SelectKeypoints(mesh.value().vertices, num_keypoints);
      if (!fps.ok()) return util::InvalidArgument(model_path.string() + ": " + fps.status().message());
      keypoints.obj_id = obj_id;
      keypoints.keypoints = std::move(fps).value();
      keypoints.center = info.BoxCenter();
      keypoints.method = "fps";
      keypoints.first = "center";
    }
    auto model = ToObjectModel(mesh.value(), info, &keypoints);
    if (!model.ok()) return util::Status(model.status().code(), model_path.string() + ": " + model.status().message());
    objects.emplace(obj_id, std::move(model).value());
  }
  return objects;
}

}  // namespace posevote::pipeline
