// A small rendered BOP dataset for the evaluation tests (eval_test and the `posevote eval` CLI
// test): procedural models, GT poses, depth rendered with core/render, written with the
// project's BOP writer (io/bop_writer.h, as `posevote synth` writes its datasets): scene_gt_info
// with bop_toolkit's visibility, test_targets_bop19.json. Written by the test itself into a
// temporary folder.
//
// Layout (160×120 images, fx = fy = 180, depth_scale 0.1 mm per unit):
//   models/obj_000001.ply  L-block, no symmetry
//   models/obj_000002.ply  box, discrete symmetries (180° about x, y and z)
//   models/obj_000003.ply  24-sided cylinder, continuous symmetry about z + a discrete flip
//   test/000001/ images 0 and 1: objects 1, 2, 3 once each
//   test/000002/ image 4: object 1 twice, object 3 once
// Every object lies inside its image (checked), so the silhouette on the image is the whole one
// that scene_gt_info's px_count_all needs.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <vector>

#include "../io/io_test_util.h"
#include "posevote/geometry/mesh.h"
#include "posevote/io/bop_writer.h"
#include "posevote/io/results.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

namespace posevote::eval::testing {

struct FixtureInstance {
  int obj_id = 0;
  geometry::Rigid3d pose;  // cam_from_obj, metres
};

struct FixtureImage {
  int scene_id = 0, im_id = 0;
  std::vector<FixtureInstance> instances;
};

class BopSceneFixture {
 public:
  static constexpr int kWidth = 160;
  static constexpr int kHeight = 120;

  explicit BopSceneFixture(const std::filesystem::path& root, bool write_targets = true) : root_(root) {
    camera_ = {180.0, 180.0, 79.5, 59.5, kWidth, kHeight};
    meshes_[1] = synth::MakeLBlock(0.08, 0.05, 0.025, 0.03, 0.008);
    meshes_[2] = synth::MakeBox(0.06, 0.04, 0.03, 0.008);
    meshes_[3] = synth::MakeCylinder(0.022, 0.06, 24, 0.008);
    auto pose = [](double rx, double ry, double rz, double x, double y, double z) {
      geometry::Rigid3d p;
      p.rotation = (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
                    Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
                       .toRotationMatrix();
      p.translation = Eigen::Vector3d(x, y, z);
      return p;
    };
    images_.push_back({1,
                       0,
                       {{1, pose(0.3, 0.5, 0.2, -0.09, -0.03, 0.55)},
                        {2, pose(0.8, -0.4, 1.0, 0.02, 0.04, 0.5)},
                        {3, pose(1.2, 0.3, 0.0, 0.1, -0.04, 0.6)}}});
    images_.push_back({1,
                       1,
                       {{1, pose(-0.6, 0.9, 2.0, 0.05, 0.03, 0.5)},
                        {2, pose(0.1, 0.2, -0.5, -0.08, 0.0, 0.58)},
                        {3, pose(-0.4, 0.6, 0.0, 0.02, -0.06, 0.45)}}});
    images_.push_back({2,
                       4,
                       {{1, pose(0.2, -0.3, 0.7, -0.08, 0.02, 0.52)},
                        {1, pose(2.5, 0.4, -1.2, 0.07, 0.03, 0.56)},
                        {3, pose(0.9, 0.0, 0.0, 0.0, -0.05, 0.5)}}});
    Write(write_targets);
  }

  const std::filesystem::path& root() const { return root_; }
  const geometry::CameraIntrinsics& camera() const { return camera_; }
  const std::vector<FixtureImage>& images() const { return images_; }
  const geometry::TriangleMesh& mesh(int obj_id) const { return meshes_.at(obj_id); }
  double diameter(int obj_id) const { return diameters_.at(obj_id); }  // metres (models_info.json's, ≤ 1 ulp off)
  int num_instances() const {
    int n = 0;
    for (const FixtureImage& image : images_) n += static_cast<int>(image.instances.size());
    return n;
  }

  // Every GT pose as an estimate with score 1 (time −1), in image order.
  std::vector<io::BopResult> GroundTruthResults() const {
    std::vector<io::BopResult> results;
    for (const FixtureImage& image : images_) {
      for (const FixtureInstance& instance : image.instances) {
        io::BopResult r;
        r.scene_id = image.scene_id;
        r.im_id = image.im_id;
        r.obj_id = instance.obj_id;
        r.score = 1.0;
        r.cam_from_obj = instance.pose;
        results.push_back(r);
      }
    }
    return results;
  }

 private:
  static constexpr double kDepthScale = 0.1;  // mm per depth png unit

  void Write(bool write_targets) {
    std::filesystem::create_directories(root_ / "models");
    PV_CHECK(io::WriteBopCamera(root_ / "camera.json", {camera_, kDepthScale}).ok());
    auto half_turn = [](const Eigen::Vector3d& axis) {
      geometry::Rigid3d s;
      s.rotation = Eigen::AngleAxisd(M_PI, axis).toRotationMatrix().array().round().matrix();  // exact 0/±1
      return s;
    };
    std::map<int, io::BopModelInfo> infos;
    for (const auto& [obj_id, mesh] : meshes_) {
      io::MeshData data;
      data.vertices = mesh.vertices;
      data.faces = mesh.faces;
      PV_CHECK(io::WriteBopModel(root_ / "models", obj_id, data).ok());
      io::BopModelInfo info = io::ComputeBopModelInfo(obj_id, mesh.vertices);
      if (obj_id == 2) {
        info.symmetries_discrete = {half_turn(Eigen::Vector3d::UnitX()), half_turn(Eigen::Vector3d::UnitY()),
                                    half_turn(Eigen::Vector3d::UnitZ())};
      }
      if (obj_id == 3) {
        info.symmetries_discrete = {half_turn(Eigen::Vector3d::UnitX())};
        info.symmetries_continuous = {io::BopContinuousSymmetry{}};  // about z through the origin
      }
      diameters_[obj_id] = info.diameter_m;
      infos[obj_id] = info;
    }
    PV_CHECK(io::WriteBopModelsInfo(root_ / "models" / "models_info.json", infos).ok());

    std::map<int, io::BopSceneWriter> writers;
    std::vector<io::BopImageInfo> written;
    for (const FixtureImage& image : images_) {
      if (writers.count(image.scene_id) == 0) {
        writers.emplace(image.scene_id, io::BopSceneWriter::Create(root_, "test", image.scene_id).value());
      }
      render::Rasterizer scene = render::Rasterizer::Create(camera_).value();
      for (std::size_t g = 0; g < image.instances.size(); ++g) {
        const FixtureInstance& instance = image.instances[g];
        PV_CHECK(scene
                     .Draw(meshes_.at(instance.obj_id), instance.pose, static_cast<int>(g) + 1,
                           cv::Vec3b(60 + 60 * instance.obj_id, 200, 100))
                     .ok());
      }
      io::BopImageInfo info;
      info.scene_id = image.scene_id;
      info.im_id = image.im_id;
      info.camera = camera_;
      info.depth_scale = kDepthScale;
      io::BopImageData data;
      data.rgb = scene.rgb();
      data.depth = io::DepthToBopPng(scene.depth(), kDepthScale);
      cv::Mat depth_read;  // what a reader gets back from the PNG
      data.depth.convertTo(depth_read, CV_32F, kDepthScale / 1000.0);
      for (const FixtureInstance& instance : image.instances) {
        const cv::Mat alone = render::RenderDepth(meshes_.at(instance.obj_id), instance.pose, camera_).value();
        const cv::Mat silhouette = alone > 0;
        const cv::Mat visible = io::EstimateVisibleMaskBop19(depth_read, alone, camera_);
        io::BopGroundTruth gt;
        gt.obj_id = instance.obj_id;
        gt.cam_from_obj = instance.pose;
        gt.info = io::ComputeBopGtInfo(silhouette, {0, 0}, visible, data.depth);
        const std::array<int, 4>& box = gt.info->bbox_obj;
        PV_CHECK_MSG(box[0] > 0 && box[1] > 0 && box[0] + box[2] < kWidth - 1 && box[1] + box[3] < kHeight - 1,
                     "fixture object " << instance.obj_id << " of image " << image.im_id << " leaves the image");
        data.masks.push_back(silhouette);
        data.masks_visib.push_back(visible);
        info.ground_truth.push_back(gt);
      }
      PV_CHECK(writers.at(image.scene_id).AddImage(info, data).ok());
      info.has_ground_truth = true;
      written.push_back(info);
    }
    for (const auto& [scene_id, writer] : writers) PV_CHECK(writer.Finish().ok());
    if (write_targets) {
      PV_CHECK(io::WriteBopTargets(root_ / "test_targets_bop19.json", io::ComputeBopTargets(written)).ok());
    }
  }

  std::filesystem::path root_;
  geometry::CameraIntrinsics camera_;
  std::map<int, geometry::TriangleMesh> meshes_;
  std::map<int, double> diameters_;
  std::vector<FixtureImage> images_;
};

}  // namespace posevote::eval::testing
