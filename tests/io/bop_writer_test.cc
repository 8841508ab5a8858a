// Tests of io/bop_writer.h: a dataset written with every kind of field is read back by
// io/bop.h's BopDataset and every value compared with what was written; ValidateDataset finds
// nothing wrong with it; the gt-info and visibility helpers on hand-made images with known
// counts; the writer's refusals.
#include "posevote/io/bop_writer.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <random>

#include "io_test_util.h"
#include "posevote/geometry/mesh.h"
#include "posevote/synth/shapes.h"

namespace posevote::io {
namespace {

namespace fs = std::filesystem;
using testing::StatusIs;
using testing::TempDir;
using util::StatusCode;

// The reader converts mm → m with one multiplication; the text is exact in mm.
constexpr double kMmRoundTrip = 1e-15;

geometry::Rigid3d RandomPose(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  const Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  geometry::Rigid3d pose;
  pose.rotation = q.normalized().toRotationMatrix();
  std::uniform_real_distribution<double> xy(-0.2, 0.2), z(0.4, 1.5);
  pose.translation = {xy(rng), xy(rng), z(rng)};
  return pose;
}

cv::Mat RandomImage(std::mt19937& rng, int rows, int cols, int type, int max_value) {
  cv::Mat image(rows, cols, type);
  cv::randu(image, 0, max_value);
  (void)rng;
  return image;
}

struct Written {
  BopCamera camera;
  std::map<int, BopModelInfo> infos;
  std::map<int, MeshData> meshes;
  std::vector<BopImageInfo> images;
  std::vector<BopImageData> data;
  std::vector<BopTarget> targets;
};

Written WriteDataset(const fs::path& root) {
  std::mt19937 rng(7);
  cv::setRNGSeed(7);
  Written w;
  w.camera.intrinsics = {572.4114, 573.57043, 325.2611, 242.04899, 40, 30};
  w.camera.depth_scale = 0.1;
  EXPECT_TRUE(WriteBopCamera(root / "camera.json", w.camera).ok());

  // Object 1: a box with normals and colours, a discrete symmetry. Object 5: a cylinder with
  // texture coordinates and a texture, a continuous symmetry. Object 9: no symmetry.
  const geometry::TriangleMesh box = synth::MakeBox(0.1, 0.06, 0.04, 0.02);
  const geometry::TriangleMesh can = synth::MakeCylinder(0.03, 0.1, 12);
  const geometry::TriangleMesh block = synth::MakeLBlock(0.12, 0.08, 0.04, 0.05);
  for (auto [id, mesh] : {std::pair{1, &box}, std::pair{5, &can}, std::pair{9, &block}}) {
    MeshData m;
    m.vertices = mesh->vertices;
    m.faces = mesh->faces;
    if (id == 1) {
      m.normals = m.vertices.rowwise().normalized();
      m.colors.resize(m.vertices.rows(), 3);
      std::uniform_int_distribution<int> byte(0, 255);
      for (Eigen::Index i = 0; i < m.colors.size(); ++i) m.colors.data()[i] = static_cast<std::uint8_t>(byte(rng));
    }
    if (id == 5) {
      m.texcoords.resize(m.vertices.rows(), 2);
      std::uniform_real_distribution<float> unit(0, 1);
      for (Eigen::Index i = 0; i < m.texcoords.size(); ++i) m.texcoords.data()[i] = unit(rng);
      m.texture_file = "obj_000005.png";
    }
    const cv::Mat texture = id == 5 ? RandomImage(rng, 8, 16, CV_8UC3, 256) : cv::Mat();
    EXPECT_TRUE(WriteBopModel(root / "models", id, m, texture).ok());
    w.meshes[id] = m;
    w.infos[id] = ComputeBopModelInfo(id, m.vertices);
  }
  geometry::Rigid3d flip;
  flip.rotation = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  flip.translation = {0, 0, 0.0025};
  w.infos[1].symmetries_discrete = {flip};
  w.infos[5].symmetries_continuous = {{Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 0.001)}};
  EXPECT_TRUE(WriteBopModelsInfo(root / "models" / "models_info.json", w.infos).ok());

  util::Result<BopSceneWriter> scene = BopSceneWriter::Create(root, "test", 3);
  EXPECT_TRUE(scene.ok());
  // Image ids 0, 2, 10 (10 sorts before 2 as text: the key order must be numeric).
  const std::vector<std::vector<int>> objects = {{1, 5, 1}, {9}, {}};
  const int im_ids[3] = {0, 2, 10};
  for (int i = 0; i < 3; ++i) {
    BopImageInfo info;
    info.scene_id = 3;
    info.im_id = im_ids[i];
    info.camera = w.camera.intrinsics;
    info.camera.cx += i;  // per-image K
    info.depth_scale = i == 2 ? 1.0 : 0.1;
    if (i == 1) info.cam_from_world = RandomPose(rng);
    BopImageData data;
    data.rgb = RandomImage(rng, 30, 40, CV_8UC3, 256);
    data.depth = RandomImage(rng, 30, 40, CV_16UC1, 65536);
    for (std::size_t g = 0; g < objects[i].size(); ++g) {
      BopGroundTruth gt;
      gt.obj_id = objects[i][g];
      gt.cam_from_obj = RandomPose(rng);
      BopGtInfo gi;
      gi.bbox_obj = {-3, 4, 20 + static_cast<int>(g), 11};
      gi.bbox_visib = g == 1 ? std::array<int, 4>{-1, -1, -1, -1} : std::array<int, 4>{0, 4, 17, 11};
      gi.px_count_all = 300 + static_cast<int>(g);
      gi.px_count_valid = 200;
      gi.px_count_visib = g == 1 ? 0 : 150;
      gi.visib_fract = static_cast<double>(gi.px_count_visib) / gi.px_count_all;
      gt.info = gi;
      info.ground_truth.push_back(gt);
      data.masks.push_back(RandomImage(rng, 30, 40, CV_8UC1, 2) * 255);
      data.masks_visib.push_back(data.masks.back() & RandomImage(rng, 30, 40, CV_8UC1, 2));
    }
    EXPECT_TRUE(scene->AddImage(info, data).ok());
    info.camera.width = 40;
    info.camera.height = 30;
    info.has_ground_truth = true;
    w.images.push_back(info);
    w.data.push_back(data);
  }
  EXPECT_TRUE(scene->Finish().ok());
  w.targets = ComputeBopTargets(w.images);
  EXPECT_TRUE(WriteBopTargets(root / "test_targets_bop19.json", w.targets).ok());
  return w;
}

void ExpectPoseNear(const geometry::Rigid3d& a, const geometry::Rigid3d& b) {
  EXPECT_EQ(a.rotation, b.rotation);  // written with the shortest exact text
  EXPECT_LT((a.translation - b.translation).cwiseAbs().maxCoeff(), kMmRoundTrip * 10);
}

TEST(BopWriterTest, RoundTripThroughTheReader) {
  const TempDir dir;
  const Written w = WriteDataset(dir.path());
  util::Result<BopDataset> dataset = BopDataset::Open(dir.path());
  ASSERT_TRUE(dataset.ok()) << dataset.status().ToString();

  const geometry::CameraIntrinsics& k = dataset->camera().intrinsics;
  EXPECT_EQ(k.fx, w.camera.intrinsics.fx);
  EXPECT_EQ(k.fy, w.camera.intrinsics.fy);
  EXPECT_EQ(k.cx, w.camera.intrinsics.cx);
  EXPECT_EQ(k.cy, w.camera.intrinsics.cy);
  EXPECT_EQ(k.width, 40);
  EXPECT_EQ(k.height, 30);
  EXPECT_EQ(dataset->camera().depth_scale, 0.1);

  ASSERT_EQ(dataset->model_infos().size(), 3u);
  for (const auto& [id, expected] : w.infos) {
    const BopModelInfo& got = dataset->model_infos().at(id);
    EXPECT_EQ(got.obj_id, id);
    EXPECT_NEAR(got.diameter_m, expected.diameter_m, kMmRoundTrip);
    EXPECT_LT((got.min_m - expected.min_m).cwiseAbs().maxCoeff(), kMmRoundTrip);
    EXPECT_LT((got.size_m - expected.size_m).cwiseAbs().maxCoeff(), kMmRoundTrip);
    ASSERT_EQ(got.symmetries_discrete.size(), expected.symmetries_discrete.size());
    for (std::size_t s = 0; s < got.symmetries_discrete.size(); ++s) {
      ExpectPoseNear(got.symmetries_discrete[s], expected.symmetries_discrete[s]);
    }
    ASSERT_EQ(got.symmetries_continuous.size(), expected.symmetries_continuous.size());
    for (std::size_t s = 0; s < got.symmetries_continuous.size(); ++s) {
      EXPECT_EQ(got.symmetries_continuous[s].axis, expected.symmetries_continuous[s].axis);
      EXPECT_LT((got.symmetries_continuous[s].offset_m - expected.symmetries_continuous[s].offset_m).norm(),
                kMmRoundTrip);
    }
    // The model: positions written in mm as float text, read back × 0.001 in float.
    util::Result<MeshData> mesh = dataset->LoadModel(id);
    ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
    const MeshData& m = w.meshes.at(id);
    ASSERT_EQ(mesh->vertices.rows(), m.vertices.rows());
    EXPECT_LT((mesh->vertices - m.vertices).cwiseAbs().maxCoeff(), 1e-7f);
    EXPECT_EQ(mesh->faces, m.faces);
    EXPECT_EQ(mesh->normals, m.normals);
    EXPECT_EQ(mesh->colors, m.colors);
    EXPECT_EQ(mesh->texcoords, m.texcoords);
    EXPECT_EQ(mesh->texture_file, m.texture_file);
  }
  EXPECT_TRUE(fs::exists(dir.path() / "models" / "obj_000005.png"));

  ASSERT_EQ(dataset->scene_ids(), std::vector<int>{3});
  util::Result<std::vector<int>> ids = dataset->ImageIds(3);
  ASSERT_TRUE(ids.ok()) << ids.status().ToString();
  EXPECT_EQ(*ids, (std::vector<int>{0, 2, 10}));
  for (std::size_t i = 0; i < w.images.size(); ++i) {
    const BopImageInfo& expected = w.images[i];
    util::Result<BopFrame> frame = dataset->LoadFrame(3, expected.im_id, {true, true, true, true});
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    const BopImageInfo& got = frame->info;
    EXPECT_EQ(got.scene_id, 3);
    EXPECT_EQ(got.camera.fx, expected.camera.fx);
    EXPECT_EQ(got.camera.fy, expected.camera.fy);
    EXPECT_EQ(got.camera.cx, expected.camera.cx);
    EXPECT_EQ(got.camera.cy, expected.camera.cy);
    EXPECT_EQ(got.camera.width, 40);
    EXPECT_EQ(got.camera.height, 30);
    EXPECT_EQ(got.depth_scale, expected.depth_scale);
    ASSERT_EQ(got.cam_from_world.has_value(), expected.cam_from_world.has_value());
    if (got.cam_from_world) ExpectPoseNear(*got.cam_from_world, *expected.cam_from_world);
    EXPECT_TRUE(got.has_ground_truth);
    ASSERT_EQ(got.ground_truth.size(), expected.ground_truth.size());
    for (std::size_t g = 0; g < got.ground_truth.size(); ++g) {
      const BopGroundTruth& a = got.ground_truth[g];
      const BopGroundTruth& b = expected.ground_truth[g];
      EXPECT_EQ(a.obj_id, b.obj_id);
      ExpectPoseNear(a.cam_from_obj, b.cam_from_obj);
      ASSERT_TRUE(a.info.has_value());
      EXPECT_EQ(a.info->bbox_obj, b.info->bbox_obj);
      EXPECT_EQ(a.info->bbox_visib, b.info->bbox_visib);
      EXPECT_EQ(a.info->px_count_all, b.info->px_count_all);
      EXPECT_EQ(a.info->px_count_valid, b.info->px_count_valid);
      EXPECT_EQ(a.info->px_count_visib, b.info->px_count_visib);
      EXPECT_EQ(a.info->visib_fract, b.info->visib_fract);
      EXPECT_EQ(cv::norm(frame->masks[g], w.data[i].masks[g] != 0, cv::NORM_INF), 0);
      EXPECT_EQ(cv::norm(frame->masks_visib[g], w.data[i].masks_visib[g] != 0, cv::NORM_INF), 0);
    }
    EXPECT_EQ(cv::norm(frame->rgb, w.data[i].rgb, cv::NORM_INF), 0);
    // depth [m] = png · depth_scale / 1000, in float.
    cv::Mat expected_depth;
    w.data[i].depth.convertTo(expected_depth, CV_32F, expected.depth_scale / 1000.0);
    EXPECT_LT(cv::norm(frame->depth, expected_depth, cv::NORM_INF), 1e-5);
    EXPECT_EQ(cv::norm(DepthToBopPng(frame->depth, expected.depth_scale), w.data[i].depth, cv::NORM_INF), 0);
  }

  util::Result<std::vector<BopTarget>> targets = dataset->LoadTargets();
  ASSERT_TRUE(targets.ok()) << targets.status().ToString();
  // Image 0: object 1 twice (visib 0.5 and 0.5), object 5 once but invisible → no target.
  ASSERT_EQ(targets->size(), 2u);
  EXPECT_EQ((*targets)[0].im_id, 0);
  EXPECT_EQ((*targets)[0].obj_id, 1);
  EXPECT_EQ((*targets)[0].inst_count, 2);
  EXPECT_EQ((*targets)[1].im_id, 2);
  EXPECT_EQ((*targets)[1].obj_id, 9);
  EXPECT_EQ((*targets)[1].inst_count, 1);

  BopValidateOptions validate;
  validate.decode_images = true;
  validate.check_masks = true;
  validate.load_models = true;
  const util::Diagnostics diagnostics = ValidateDataset(*dataset, validate);
  EXPECT_FALSE(diagnostics.has_errors()) << diagnostics.ToString();
}

TEST(BopWriterTest, SameInputGivesIdenticalBytes) {
  const TempDir a, b;
  WriteDataset(a.path());
  WriteDataset(b.path());
  for (const char* file : {"camera.json", "models/models_info.json", "models/obj_000001.ply",
                           "test/000003/scene_gt.json", "test/000003/scene_gt_info.json",
                           "test/000003/scene_camera.json", "test/000003/depth/000000.png",
                           "test_targets_bop19.json"}) {
    EXPECT_EQ(testing::ReadFile(a / file), testing::ReadFile(b / file)) << file;
  }
}

TEST(BopWriterTest, GtInfoCountsAndBoxes) {
  // A 6×4 image on a 10×8 canvas at offset (2, 2); the silhouette covers canvas columns 1..4 of
  // rows 3..4 (8 pixels, 2 of them left of the image); depth is valid on image column 1 only.
  cv::Mat canvas(8, 10, CV_8UC1, cv::Scalar(0));
  canvas(cv::Rect(1, 3, 4, 2)).setTo(1);
  cv::Mat visible(4, 6, CV_8UC1, cv::Scalar(0));
  visible.at<std::uint8_t>(1, 2) = 255;
  cv::Mat depth(4, 6, CV_16UC1, cv::Scalar(0));
  depth.col(1).setTo(100);
  const BopGtInfo info = ComputeBopGtInfo(canvas, {2, 2}, visible, depth);
  EXPECT_EQ(info.px_count_all, 8);
  EXPECT_EQ(info.bbox_obj, (std::array<int, 4>{-1, 1, 3, 1}));
  EXPECT_EQ(info.px_count_valid, 2);  // image column 1, rows 1 and 2
  EXPECT_EQ(info.px_count_visib, 1);
  EXPECT_EQ(info.bbox_visib, (std::array<int, 4>{2, 1, 0, 0}));
  EXPECT_DOUBLE_EQ(info.visib_fract, 1.0 / 8);
  const BopGtInfo empty = ComputeBopGtInfo(cv::Mat(8, 10, CV_8UC1, cv::Scalar(0)), {2, 2}, visible * 0, depth);
  EXPECT_EQ(empty.bbox_obj, (std::array<int, 4>{-1, -1, -1, -1}));
  EXPECT_EQ(empty.visib_fract, 0);
}

TEST(BopWriterTest, VisibilityFollowsBop19) {
  // On the principal point the distance equals the depth; off it, both scale by the same ray
  // factor, so the test is on δ / factor in depth.
  const geometry::CameraIntrinsics k{100, 100, 1, 0, 3, 1};
  cv::Mat gt(1, 3, CV_32FC1, cv::Scalar(1.0f)), test(1, 3, CV_32FC1);
  test.at<float>(0, 0) = 0.99f;  // ray factor √(1.0001): 1 cm in front, within δ = 15 mm
  test.at<float>(0, 1) = 0.98f;  // 2 cm in front: occluded
  test.at<float>(0, 2) = 0.0f;   // no depth: visible
  cv::Mat visible = EstimateVisibleMaskBop19(test, gt, k);
  EXPECT_EQ(visible.at<std::uint8_t>(0, 0), 255);
  EXPECT_EQ(visible.at<std::uint8_t>(0, 1), 0);
  EXPECT_EQ(visible.at<std::uint8_t>(0, 2), 255);
  gt.at<float>(0, 2) = 0;
  EXPECT_EQ(EstimateVisibleMaskBop19(test, gt, k).at<std::uint8_t>(0, 2), 0);
}

TEST(BopWriterTest, RefusesBadInput) {
  const TempDir dir;
  util::Result<BopSceneWriter> scene = BopSceneWriter::Create(dir.path(), "test", 1);
  ASSERT_TRUE(scene.ok());
  BopImageInfo info;
  info.camera = {100, 100, 10, 10, 20, 20};
  BopImageData data;
  data.rgb = cv::Mat(20, 20, CV_8UC3, cv::Scalar(0));
  data.depth = cv::Mat(20, 20, CV_32FC1, cv::Scalar(0));
  EXPECT_TRUE(StatusIs(scene->AddImage(info, data), StatusCode::kInvalidArgument, {"depth must be CV_16UC1"}));
  data.depth = cv::Mat(20, 20, CV_16UC1, cv::Scalar(0));
  info.ground_truth.resize(1);
  data.masks = {cv::Mat(20, 20, CV_8UC1), cv::Mat(20, 20, CV_8UC1)};
  EXPECT_TRUE(StatusIs(scene->AddImage(info, data), StatusCode::kInvalidArgument, {"2 masks for 1"}));
  data.masks.clear();
  EXPECT_TRUE(scene->AddImage(info, data).ok());
  EXPECT_TRUE(StatusIs(scene->AddImage(info, data), StatusCode::kInvalidArgument, {"repeated"}));
  EXPECT_TRUE(StatusIs(BopSceneWriter::Create(dir.path(), "test", -1).status(), StatusCode::kInvalidArgument,
                       {"negative scene id"}));
  BopCamera camera;
  EXPECT_TRUE(StatusIs(WriteBopCamera(dir / "camera.json", camera), StatusCode::kInvalidArgument, {"camera.json"}));
}

}  // namespace
}  // namespace posevote::io
