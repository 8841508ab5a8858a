// Synthetic objects and frames (synth/scene.h).
#include "posevote/synth/scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <set>

#include "posevote/geometry/mesh.h"
#include "posevote/render/rasterizer.h"

namespace posevote::synth {
namespace {

using pipeline::Frame;
using pipeline::ObjectGroundTruth;
using pipeline::ObjectModel;
using pipeline::ObjectSet;

bool SameMat(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  cv::Mat difference;
  cv::absdiff(a, b, difference);
  return cv::countNonZero(difference.reshape(1)) == 0;
}

TEST(SyntheticTest, ObjectsHaveModelInformation) {
  const ObjectSet objects = MakeSyntheticObjects(5).value();
  ASSERT_EQ(objects.size(), 5u);
  const std::vector<std::string> names = {"l_block", "can", "handle_box", "box", "l_block_2"};
  const std::vector<bool> symmetric = {false, true, false, true, false};
  for (int id = 1; id <= 5; ++id) {
    const ObjectModel& object = objects.at(id);
    EXPECT_EQ(object.obj_id, id);
    EXPECT_EQ(object.name, names[static_cast<std::size_t>(id - 1)]);
    EXPECT_EQ(object.symmetric, symmetric[static_cast<std::size_t>(id - 1)]);
    EXPECT_EQ(object.keypoints.rows(), 8);
    EXPECT_GT(object.vertices.rows(), 100);
    EXPECT_LT(object.center.norm(), 1e-8);
    const geometry::ModelInfo info = geometry::ComputeModelInfo(object.vertices);
    EXPECT_EQ(object.diameter, info.diameter);
    EXPECT_EQ(object.radius, info.radius);
    EXPECT_GT(geometry::SignedVolume(ObjectMesh(object)), 0);
    // Keypoints are mesh vertices.
    for (Eigen::Index k = 0; k < object.keypoints.rows(); ++k) {
      const Eigen::VectorXd distance =
          (object.vertices.cast<double>().rowwise() - object.keypoints.row(k)).rowwise().norm();
      EXPECT_EQ(distance.minCoeff(), 0.0);
    }
  }
  // The box: its diameter is the space diagonal (float vertex rounding, 1e-7).
  EXPECT_NEAR(objects.at(4).diameter, std::sqrt(0.1 * 0.1 + 0.07 * 0.07 + 0.035 * 0.035), 1e-7);
  // The second cycle is scaled by 0.85.
  EXPECT_NEAR(objects.at(5).diameter, 0.85 * objects.at(1).diameter, 1e-7);
  EXPECT_EQ(MakeSyntheticObjects(0).status().code(), util::StatusCode::kInvalidArgument);
}

TEST(SyntheticTest, SameSeedGivesIdenticalFrames) {
  const ObjectSet objects = MakeSyntheticObjects(4).value();
  SyntheticSceneOptions options;
  options.depth_noise_m = 0.002;
  const Frame a = RenderSyntheticFrame(objects, options, 17).value();
  const Frame b = RenderSyntheticFrame(objects, options, 17).value();
  const Frame c = RenderSyntheticFrame(objects, options, 18).value();
  EXPECT_TRUE(SameMat(a.rgb, b.rgb));
  EXPECT_TRUE(SameMat(a.depth, b.depth));
  EXPECT_TRUE(SameMat(a.label_map, b.label_map));
  ASSERT_EQ(a.ground_truth.size(), b.ground_truth.size());
  for (std::size_t i = 0; i < a.ground_truth.size(); ++i) {
    EXPECT_EQ(a.ground_truth[i].obj_id, b.ground_truth[i].obj_id);
    EXPECT_EQ(a.ground_truth[i].cam_from_obj.ToMatrix(), b.ground_truth[i].cam_from_obj.ToMatrix());
  }
  EXPECT_EQ(a.frame_id, "synthetic_17");
  EXPECT_FALSE(SameMat(a.depth, c.depth));
}

TEST(SyntheticTest, FrameIsConsistentWithItsGroundTruth) {
  const ObjectSet objects = MakeSyntheticObjects(4).value();
  const SyntheticSceneOptions options;
  for (const std::uint64_t seed : {1u, 2u, 3u, 4u, 5u}) {
    const Frame frame = RenderSyntheticFrame(objects, options, seed).value();
    ASSERT_EQ(frame.rgb.type(), CV_8UC3);
    ASSERT_EQ(frame.depth.type(), CV_32FC1);
    ASSERT_EQ(frame.label_map.type(), CV_32SC1);
    EXPECT_EQ(frame.depth.cols, 640);
    EXPECT_EQ(frame.depth.rows, 480);
    EXPECT_EQ(frame.camera.fx, 1066.778);
    ASSERT_EQ(frame.ground_truth.size(), 4u);
    // The table covers the whole view: every pixel has depth.
    EXPECT_EQ(cv::countNonZero(frame.depth), 640 * 480);
    for (const ObjectGroundTruth& gt : frame.ground_truth) {
      const ObjectModel& object = objects.at(gt.obj_id);
      const double z = (gt.cam_from_obj * object.center).z();
      EXPECT_GE(z, options.min_depth_m);
      EXPECT_LE(z, options.max_depth_m);
      // Labelled pixels carry exactly the depth of the object rendered alone at its GT pose.
      const cv::Mat alone = render::RenderDepth(ObjectMesh(object), gt.cam_from_obj, frame.camera).value();
      const cv::Mat mask = frame.label_map == gt.obj_id;
      const int shown = cv::countNonZero(mask);
      const int silhouette = cv::countNonZero(alone);
      EXPECT_GE(shown, options.min_visible_fraction * silhouette) << "seed " << seed << " object " << gt.obj_id;
      EXPECT_GT(shown, 500);
      cv::Mat mismatch = (frame.depth != alone) & mask;
      EXPECT_EQ(cv::countNonZero(mismatch), 0);
      // Not cut by the border: no silhouette pixel on the outermost rows and columns.
      EXPECT_EQ(cv::countNonZero(alone.row(0)) + cv::countNonZero(alone.row(479)) + cv::countNonZero(alone.col(0)) +
                    cv::countNonZero(alone.col(639)),
                0);
    }
    // Bounding spheres are disjoint, so no two objects interpenetrate.
    for (std::size_t i = 0; i < frame.ground_truth.size(); ++i) {
      for (std::size_t j = i + 1; j < frame.ground_truth.size(); ++j) {
        const ObjectModel& a = objects.at(frame.ground_truth[i].obj_id);
        const ObjectModel& b = objects.at(frame.ground_truth[j].obj_id);
        const Eigen::Vector3d ca = frame.ground_truth[i].cam_from_obj * a.center;
        const Eigen::Vector3d cb = frame.ground_truth[j].cam_from_obj * b.center;
        EXPECT_GE((ca - cb).norm(), a.radius + b.radius);
      }
    }
    // Only background and the drawn ids appear in the label map.
    std::set<int> labels;
    for (int v = 0; v < frame.label_map.rows; ++v) {
      for (int u = 0; u < frame.label_map.cols; ++u) labels.insert(frame.label_map.at<int>(v, u));
    }
    EXPECT_EQ(labels, (std::set<int>{0, 1, 2, 3, 4}));
  }
}

TEST(SyntheticTest, WithoutTableTheBackgroundIsEmpty) {
  const ObjectSet objects = MakeSyntheticObjects(3).value();
  SyntheticSceneOptions options;
  options.table = false;
  const Frame frame = RenderSyntheticFrame(objects, options, 9).value();
  EXPECT_EQ(cv::countNonZero(frame.depth), cv::countNonZero(frame.label_map));
  EXPECT_EQ(cv::countNonZero((frame.depth > 0) != (frame.label_map > 0)), 0);
}

TEST(SyntheticTest, SubsetAndNoise) {
  const ObjectSet objects = MakeSyntheticObjects(6).value();
  SyntheticSceneOptions options;
  options.objects_per_frame = 2;
  const Frame clean = RenderSyntheticFrame(objects, options, 21).value();
  ASSERT_EQ(clean.ground_truth.size(), 2u);
  EXPECT_LT(clean.ground_truth[0].obj_id, clean.ground_truth[1].obj_id);

  options.depth_noise_m = 0.003;
  const Frame noisy = RenderSyntheticFrame(objects, options, 21).value();
  EXPECT_TRUE(SameMat(clean.label_map, noisy.label_map));
  cv::Mat difference = noisy.depth - clean.depth;
  cv::Scalar mean, stddev;
  cv::meanStdDev(difference, mean, stddev);
  // 307 200 samples: the sample standard deviation is within 1 % of σ with overwhelming
  // probability; the mean within 5 σ/√n ≈ 3e-5 m of 0.
  EXPECT_NEAR(stddev[0], 0.003, 0.03 * 0.003);
  EXPECT_NEAR(mean[0], 0.0, 5e-5);
}

TEST(SyntheticTest, RejectsInvalidOptionsAndImpossibleScenes) {
  const ObjectSet objects = MakeSyntheticObjects(2).value();
  SyntheticSceneOptions options;
  options.min_depth_m = 2;
  options.max_depth_m = 1;
  EXPECT_EQ(RenderSyntheticFrame(objects, options, 0).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(RenderSyntheticFrame(ObjectSet(), SyntheticSceneOptions(), 0).status().code(),
            util::StatusCode::kInvalidArgument);
  ObjectSet without_faces = objects;
  without_faces.at(1).faces.resize(0, 3);
  EXPECT_EQ(RenderSyntheticFrame(without_faces, SyntheticSceneOptions(), 0).status().code(),
            util::StatusCode::kInvalidArgument);
  // Objects this close cannot fit the view.
  options = {};
  options.min_depth_m = options.max_depth_m = 0.12;
  options.max_attempts_per_object = 5;
  options.max_restarts = 2;
  EXPECT_EQ(RenderSyntheticFrame(objects, options, 0).status().code(), util::StatusCode::kDegenerate);
}

}  // namespace
}  // namespace posevote::synth
