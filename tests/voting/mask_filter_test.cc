// The center-cluster mask filter (pipeline/mask_filter.h) on constructed scenes.
#include "posevote/pipeline/mask_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <span>
#include <vector>

#include "voting/meanshift.h"
#include "voting/wvwv.h"

namespace posevote::pipeline {
namespace {

// Two objects 0.3 m apart (radius 0.1 m), points in a 0.1 m cube around each center, exact
// center offsets p − center. Ground truth per point in `truth`; `labels` as a sloppy
// segmentation would give them.
struct Scene {
  FieldPrediction prediction;
  Points3f points;
  std::vector<int> truth;  // the label the filter should produce
  std::map<int, double> radius_m{{1, 0.1}, {2, 0.1}};
  Eigen::Vector3d centers[3] = {{0, 0, 0}, {-0.15, 0.0, 0.8}, {0.15, 0.0, 0.8}};
};

Scene MakeScene() {
  Scene scene;
  std::mt19937 rng(61);
  std::uniform_real_distribution<double> cube(-0.05, 0.05);
  struct Row {
    Eigen::Vector3d point, center_offset;
    int label, truth;
  };
  std::vector<Row> rows;
  for (int object : {1, 2}) {
    for (int k = 0; k < 150; ++k) {
      const Eigen::Vector3d p = scene.centers[object] + Eigen::Vector3d(cube(rng), cube(rng), cube(rng));
      int label = object;
      if (object == 1 && k < 15) label = 2;  // object 1 points segmented as object 2
      if (object == 2 && k < 10) label = 1;  // and the other way round
      rows.push_back({p, p - scene.centers[object], label, object});
    }
  }
  // Points labelled 2 whose center offsets point nowhere near either object: the reference
  // keeps their label (it never makes a point background).
  for (int k = 0; k < 5; ++k) {
    const Eigen::Vector3d p = scene.centers[1] + Eigen::Vector3d(cube(rng), cube(rng), cube(rng));
    rows.push_back({p, p - Eigen::Vector3d(1.0, 1.0, 2.0), 2, 2});
  }
  // Background points: never touched, even with offsets pointing right at object 1's center.
  for (int k = 0; k < 20; ++k) {
    const Eigen::Vector3d p = scene.centers[1] + Eigen::Vector3d(cube(rng), cube(rng), 0.3 + cube(rng));
    rows.push_back({p, p - scene.centers[1], 0, 0});
  }
  const int n = static_cast<int>(rows.size());
  scene.points.resize(n, 3);
  FieldPrediction& prediction = scene.prediction;
  prediction.num_keypoints = 1;  // field 0: a keypoint (unused here), field 1: the center
  prediction.has_center = true;
  prediction.offsets.assign(2, Points3f::Zero(n, 3));
  prediction.labels.resize(n);
  for (int i = 0; i < n; ++i) {
    scene.points.row(i) = rows[i].point.transpose().cast<float>();
    prediction.offsets[0].row(i) = Eigen::RowVector3f(0.01f, 0.02f, 0.03f);
    prediction.offsets[1].row(i) = rows[i].center_offset.transpose().cast<float>();
    prediction.labels[i] = rows[i].label;
    scene.truth.push_back(rows[i].truth);
  }
  return scene;
}

std::unique_ptr<voting::WvwvVoter> AllPointsWvwv() {
  voting::WvwvOptions options;
  options.top_k = 0;  // DFTr votes the filter's centers with every point of the class
  return voting::WvwvVoter::Create(options).value();
}

TEST(MaskFilterTest, RecoversTheTrueMasksOfTwoObjects) {
  const Scene scene = MakeScene();
  const std::unique_ptr<voting::WvwvVoter> wvwv = AllPointsWvwv();
  auto result = FilterMaskByCenters(scene.prediction, scene.points, scene.radius_m, 0.8, *wvwv);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->labels, scene.truth);
  EXPECT_EQ(result->num_relabelled, 25);
  ASSERT_EQ(result->centers.size(), 2u);
  EXPECT_TRUE(result->skipped.empty());
  // The centers come from the sloppy masks, so they are pulled by the mislabelled votes, but by
  // far less than 0.8 r.
  for (int object : {1, 2}) EXPECT_LT((result->centers.at(object) - scene.centers[object]).norm(), 0.04);
}

TEST(MaskFilterTest, WorksWithAnyVoter) {
  const Scene scene = MakeScene();
  const auto meanshift = voting::MeanShiftVoter::Create(voting::MeanShiftOptions{}).value();
  auto result = FilterMaskByCenters(scene.prediction, scene.points, scene.radius_m, 0.8, *meanshift);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->labels, scene.truth);
  // MeanShift finds the dense mode exactly despite the mislabelled votes.
  for (int object : {1, 2}) EXPECT_LT((result->centers.at(object) - scene.centers[object]).norm(), 1e-5);
}

// The rule itself, with the voted centers the filter reports: nearest center (lower id on a
// tie), relabel only within radius_factor · radius of that class, otherwise keep the label.
TEST(MaskFilterTest, RelabelsOnlyWithinTheRadiusOfTheNearestClass) {
  Scene scene = MakeScene();
  scene.radius_m[2] = 0.02;  // limit 16 mm: most of class 2's votes now fall outside
  const std::unique_ptr<voting::WvwvVoter> wvwv = AllPointsWvwv();
  auto result = FilterMaskByCenters(scene.prediction, scene.points, scene.radius_m, 0.8, *wvwv);
  ASSERT_TRUE(result.ok());
  for (int i = 0; i < scene.prediction.num_points(); ++i) {
    const int label = scene.prediction.labels[i];
    if (label == 0) {
      EXPECT_EQ(result->labels[i], 0);
      continue;
    }
    const Eigen::Vector3d q =
        scene.points.row(i).transpose().cast<double>() - scene.prediction.offsets[1].row(i).transpose().cast<double>();
    const double d1 = (q - result->centers.at(1)).norm(), d2 = (q - result->centers.at(2)).norm();
    const int nearest = d2 < d1 ? 2 : 1;
    const double limit = 0.8 * scene.radius_m.at(nearest);
    EXPECT_EQ(result->labels[i], std::min(d1, d2) < limit ? nearest : label) << "point " << i;
  }
}

TEST(MaskFilterTest, AClassWithoutACenterIsSkipped) {
  Scene scene = MakeScene();
  const int n = scene.prediction.num_points();
  for (int k = 0; k < 4; ++k) {
    scene.prediction.labels[n - 1 - k] = 3;  // background points relabelled as an object 3 ...
    scene.prediction.offsets[1].row(n - 1 - k).setConstant(std::numeric_limits<float>::quiet_NaN());  // ... no center
  }
  scene.radius_m[3] = 0.05;
  const std::unique_ptr<voting::WvwvVoter> wvwv = AllPointsWvwv();
  auto result = FilterMaskByCenters(scene.prediction, scene.points, scene.radius_m, 0.8, *wvwv);
  ASSERT_TRUE(result.ok());
  ASSERT_EQ(result->skipped.count(3), 1u);
  EXPECT_EQ(result->skipped.at(3).code(), util::StatusCode::kDegenerate);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(result->labels[n - 1 - k], 3);
}

TEST(MaskFilterTest, AClassWithoutAModelBecomesBackground) {
  // A network that knows more objects than the scene has models for (configs/dftr.yaml's 21
  // classes on a 6-object dataset): class 2 has no radius, so its points become background, it
  // is reported as skipped, and class 1 is filtered exactly as with class 2's points unlabelled.
  const Scene scene = MakeScene();
  const std::unique_ptr<voting::WvwvVoter> wvwv = AllPointsWvwv();
  const std::map<int, double> only_one = {{1, scene.radius_m.at(1)}};
  auto result = FilterMaskByCenters(scene.prediction, scene.points, only_one, 0.8, *wvwv);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  ASSERT_EQ(result->skipped.count(2), 1u);
  EXPECT_EQ(result->skipped.at(2).code(), util::StatusCode::kNotFound);
  EXPECT_EQ(result->centers.count(2), 0u);
  FieldPrediction without_two = scene.prediction;
  for (int& label : without_two.labels) label = label == 2 ? 0 : label;
  auto reference = FilterMaskByCenters(without_two, scene.points, only_one, 0.8, *wvwv);
  ASSERT_TRUE(reference.ok());
  EXPECT_EQ(result->labels, reference->labels);
  for (int label : result->labels) EXPECT_NE(label, 2);
}

// Two copies of object 1 far apart (A, B) and object 2 (C) whose center is 7 cm from B's, with
// exact center offsets; 10 of B's points are segmented as object 2. One voted center per class
// lies between A and B, so B's points are nearer object 2's center and are lost to it; with the
// instance modes of SplitByInstance as candidates every point of both copies is object 1.
TEST(MaskFilterTest, SeveralInstancesKeepThePointsOfEveryCopy) {
  const Eigen::Vector3d a(-0.25, 0, 0.8), b(0.25, 0, 0.8), c(0.25, 0.07, 0.8);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> cube(-0.05, 0.05);
  std::vector<Eigen::Vector3d> point, center;
  std::vector<int> label, truth;
  const auto add = [&](const Eigen::Vector3d& at, int count, int lab, int tru) {
    for (int k = 0; k < count; ++k) {
      point.push_back(at + Eigen::Vector3d(cube(rng), cube(rng), cube(rng)));
      center.push_back(at);
      label.push_back(lab);
      truth.push_back(tru);
    }
  };
  add(a, 80, 1, 1);
  add(b, 60, 1, 1);
  add(b, 10, 2, 1);
  add(c, 80, 2, 2);
  const int n = static_cast<int>(point.size());
  FieldPrediction prediction;
  prediction.num_keypoints = 1;
  prediction.has_center = true;
  prediction.offsets.assign(2, Points3f::Zero(n, 3));
  prediction.labels = label;
  Points3f points(n, 3);
  for (int i = 0; i < n; ++i) {
    points.row(i) = point[i].transpose().cast<float>();
    prediction.offsets[1].row(i) = (point[i] - center[i]).transpose().cast<float>();
  }
  const std::map<int, double> radius{{1, 0.1}, {2, 0.1}};

  // One center per class: copy B's 60 object-1 points go to object 2.
  auto voted = FilterMaskByCenters(prediction, points, radius, 0.8, *AllPointsWvwv());
  ASSERT_TRUE(voted.ok()) << voted.status().ToString();
  int lost = 0;
  for (int i = 80; i < 140; ++i) lost += voted->labels[i] == 2 ? 1 : 0;
  EXPECT_EQ(lost, 60);

  const std::vector<ObjectVotes> instances =
      SplitByInstance(prediction, points, {{1, 0.2}, {2, 0.2}}, InstanceOptions{2, 0.2, 20});
  auto result = FilterMaskByCenters(prediction, points, radius, 0.8, std::span<const ObjectVotes>(instances));
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->labels, truth);
  EXPECT_EQ(result->num_relabelled, 10);
  EXPECT_TRUE(result->skipped.empty());
  EXPECT_TRUE(result->centers.empty());
  // The candidates: object 1's two modes (A with 80 points first), then object 2's (C, pulled
  // a little towards B by the 10 mislabelled votes, which are too few to be an instance).
  ASSERT_EQ(result->candidates.size(), 3u);
  EXPECT_EQ(result->candidates[0].first, 1);
  EXPECT_LT((result->candidates[0].second - a).norm(), 1e-5);
  EXPECT_EQ(result->candidates[1].first, 1);
  EXPECT_LT((result->candidates[1].second - b).norm(), 1e-5);
  EXPECT_EQ(result->candidates[2].first, 2);
  EXPECT_LT((result->candidates[2].second - c).norm(), 0.01);

  // No instance center for a labelled class: skipped, its points keep their labels.
  auto without_two = FilterMaskByCenters(prediction, points, radius, 0.8, std::span<const ObjectVotes>(instances).first(2));
  ASSERT_TRUE(without_two.ok());
  ASSERT_EQ(without_two->skipped.count(2), 1u);
  EXPECT_EQ(without_two->skipped.at(2).code(), util::StatusCode::kNotFound);
}

TEST(MaskFilterTest, RejectsBadInputs) {
  const Scene scene = MakeScene();
  const std::unique_ptr<voting::WvwvVoter> wvwv = AllPointsWvwv();
  const auto code = [&](const FieldPrediction& prediction, const Points3f& points, const std::map<int, double>& radius,
                        double factor) {
    return FilterMaskByCenters(prediction, points, radius, factor, *wvwv).status().code();
  };
  using util::StatusCode;
  EXPECT_EQ(code(scene.prediction, scene.points.topRows(10), scene.radius_m, 0.8), StatusCode::kInvalidArgument);
  EXPECT_EQ(code(scene.prediction, scene.points, {{1, 0.1}, {2, 0.0}}, 0.8), StatusCode::kInvalidArgument);
  EXPECT_EQ(code(scene.prediction, scene.points, {{1, 0.1}, {2, std::nan("")}}, 0.8), StatusCode::kInvalidArgument);
  EXPECT_EQ(code(scene.prediction, scene.points, scene.radius_m, 0.0), StatusCode::kInvalidArgument);
  FieldPrediction no_center = scene.prediction;
  no_center.has_center = false;
  no_center.offsets.pop_back();
  EXPECT_EQ(code(no_center, scene.points, scene.radius_m, 0.8), StatusCode::kInvalidArgument);
  FieldPrediction directions = scene.prediction;
  directions.offsets_have_magnitude = false;
  EXPECT_EQ(code(directions, scene.points, scene.radius_m, 0.8), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace posevote::pipeline
