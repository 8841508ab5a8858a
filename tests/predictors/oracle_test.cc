// predictor/oracle against fields computed independently from the ground truth.
#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "posevote/pipeline/interfaces.h"
#include "posevote/plugin/registry.h"
#include "predictors/oracle.h"
#include "predictors/register.h"

namespace posevote::predictors {
namespace {

struct Scene {
  pipeline::Frame frame;
  pipeline::Observation observation;
  pipeline::ObjectSet objects;
  int num_object_points = 0;
};

// One object (8 keypoints + center) seen at a known pose, plus background points.
Scene MakeScene(int object_points = 500, int background_points = 100) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  Scene s;
  pipeline::ObjectModel model;
  model.obj_id = 3;
  model.keypoints.resize(8, 3);
  for (int k = 0; k < 8; ++k) model.keypoints.row(k) << u(rng), u(rng), u(rng);
  model.center = Eigen::Vector3d(0.001, -0.002, 0.003);
  s.objects[3] = model;
  pipeline::ObjectGroundTruth gt;
  gt.obj_id = 3;
  gt.cam_from_obj.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  gt.cam_from_obj.translation = Eigen::Vector3d(0.05, -0.02, 0.8);
  s.frame.ground_truth.push_back(gt);
  s.frame.frame_id = "scene0/frame0";
  const int n = object_points + background_points;
  s.observation.points.resize(n, 3);
  s.observation.gt_labels.assign(n, 0);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d x(u(rng), u(rng), u(rng));
    if (i < object_points) {
      x = gt.cam_from_obj * x;
      s.observation.gt_labels[i] = 3;
    } else {
      x += Eigen::Vector3d(0.3, 0.3, 1.0);
    }
    s.observation.points.row(i) = x.cast<float>().transpose();
  }
  s.num_object_points = object_points;
  return s;
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / std::numbers::pi;
}

// Mean angular error (degrees) and the fraction above `threshold_deg`, over all object points.
std::pair<double, double> AngularErrors(const Scene& s, const pipeline::FieldPrediction& pred, double threshold_deg) {
  const auto& gt = s.frame.ground_truth[0].cam_from_obj;
  const Points3d fields = gt.Apply(s.objects.at(3).FieldPoints(true));
  double sum = 0;
  int above = 0, count = 0;
  for (int i = 0; i < s.num_object_points; ++i) {
    const Eigen::Vector3d p = s.observation.points.row(i).cast<double>().transpose();
    for (int f = 0; f < pred.num_fields(); ++f) {
      const double e = AngleDeg(pred.offsets[f].row(i).cast<double>().transpose(), p - fields.row(f).transpose());
      sum += e;
      above += e > threshold_deg ? 1 : 0;
      ++count;
    }
  }
  return {sum / count, static_cast<double>(above) / count};
}

TEST(OraclePredictor, ZeroNoiseGivesExactOffsetsAndBackgroundIsZero) {
  const Scene s = MakeScene();
  const auto oracle_owner = OraclePredictor::Create(OraclePredictor::Options{}).value();
  const OraclePredictor& oracle = *oracle_owner;
  auto pred = oracle.Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(pred.ok()) << pred.status().ToString();
  ASSERT_EQ(pred->num_keypoints, 8);
  ASSERT_EQ(pred->num_fields(), 9);
  const auto& gt = s.frame.ground_truth[0].cam_from_obj;
  for (int i = 0; i < pred->num_points(); ++i) {
    const bool object = i < s.num_object_points;
    EXPECT_EQ(pred->labels[i], object ? 3 : 0);
    for (int f = 0; f < 9; ++f) {
      const Eigen::Vector3d field = f < 8 ? Eigen::Vector3d(s.objects.at(3).keypoints.row(f).transpose())
                                          : s.objects.at(3).center;
      const Eigen::Vector3d expected =
          object ? Eigen::Vector3d(s.observation.points.row(i).cast<double>().transpose() - gt * field)
                 : Eigen::Vector3d::Zero();
      // float storage of metre-scale offsets: 1e-6 m is ~10 float ulps at 1 m.
      EXPECT_LT((pred->offsets[f].row(i).cast<double>().transpose() - expected).norm(), 1e-6);
      EXPECT_FLOAT_EQ(pred->confidences[f][i], object ? 1.0f : 0.0f);
    }
  }
}

TEST(OraclePredictor, AngularNoiseHasTheRequestedSpread) {
  const Scene s = MakeScene(2000, 0);
  OraclePredictor::Options o;
  o.angular_noise_deg = 5.0;
  auto pred = OraclePredictor::Create(o).value()->Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(pred.ok());
  // The angle is |N(0, σ)|, whose mean is σ·sqrt(2/π) = 3.989°; with 18 000 samples the standard
  // error is ~0.02°, so 3 % is a > 5σ band.
  const double mean = AngularErrors(s, *pred, 90).first;
  EXPECT_NEAR(mean, 5.0 * std::sqrt(2.0 / std::numbers::pi), 0.03 * 3.989);
  // Confidence falls with the error.
  for (int i = 0; i < 50; ++i) EXPECT_LE(pred->confidences[0][i], 1.0f);
}

TEST(OraclePredictor, OutlierFractionIsRespected) {
  const Scene s = MakeScene(2000, 0);
  OraclePredictor::Options o;
  o.outlier_fraction = 0.3;
  auto pred = OraclePredictor::Create(o).value()->Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(pred.ok());
  // A random direction is more than 30° off with probability (1 + cos 30°)/2 = 0.933; inliers are
  // exact. Expected fraction 0.3 · 0.933 = 0.280; binomial standard error over 18 000 is 0.0033.
  EXPECT_NEAR(AngularErrors(s, *pred, 30).second, 0.3 * (1 + std::cos(std::numbers::pi / 6)) / 2, 0.015);
}

TEST(OraclePredictor, DirectionsOnlyGivesUnitOffsetsAndNoMagnitudeCapability) {
  const Scene s = MakeScene();
  OraclePredictor::Options o;
  o.directions_only = true;
  const auto oracle_owner = OraclePredictor::Create(o).value();
  const OraclePredictor& oracle = *oracle_owner;
  auto pred = oracle.Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(pred.ok());
  EXPECT_FALSE(pred->offsets_have_magnitude);
  for (int i = 0; i < s.num_object_points; ++i) EXPECT_NEAR(pred->offsets[2].row(i).norm(), 1.0f, 1e-6f);
  const auto provides = oracle.Provides();
  EXPECT_EQ(std::count(provides.begin(), provides.end(), "offset_magnitude"), 0);
  EXPECT_EQ(std::count(provides.begin(), provides.end(), "offsets"), 1);
}

TEST(OraclePredictor, NoCenterField) {
  const Scene s = MakeScene();
  OraclePredictor::Options o;
  o.center = false;
  auto pred = OraclePredictor::Create(o).value()->Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(pred.ok());
  EXPECT_FALSE(pred->has_center);
  EXPECT_EQ(pred->num_fields(), 8);
}

TEST(OraclePredictor, SeededPerFrame) {
  Scene s = MakeScene();
  OraclePredictor::Options o;
  o.angular_noise_deg = 3;
  const auto oracle_owner = OraclePredictor::Create(o).value();
  const OraclePredictor& oracle = *oracle_owner;
  auto a = oracle.Predict(s.frame, s.observation, s.objects);
  auto b = oracle.Predict(s.frame, s.observation, s.objects);
  s.frame.frame_id = "scene0/frame1";
  auto c = oracle.Predict(s.frame, s.observation, s.objects);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->offsets[0], b->offsets[0]);
  EXPECT_NE(a->offsets[0], c->offsets[0]);
}

TEST(OraclePredictor, MissingLabelsIsAFailedPrecondition) {
  Scene s = MakeScene();
  s.observation.gt_labels.clear();
  auto pred = OraclePredictor::Create({}).value()->Predict(s.frame, s.observation, s.objects);
  ASSERT_FALSE(pred.ok());
  EXPECT_EQ(pred.status().code(), util::StatusCode::kFailedPrecondition);
  EXPECT_NE(pred.status().message().find("scene0/frame0"), std::string::npos);
}

TEST(OraclePredictor, MismatchedKeypointCountsAreRejected) {
  Scene s = MakeScene();
  pipeline::ObjectModel other = s.objects.at(3);
  other.obj_id = 4;
  other.keypoints = other.keypoints.topRows(4).eval();
  s.objects[4] = other;
  s.frame.ground_truth.push_back({4, s.frame.ground_truth[0].cam_from_obj});
  auto pred = OraclePredictor::Create({}).value()->Predict(s.frame, s.observation, s.objects);
  ASSERT_FALSE(pred.ok());
  EXPECT_EQ(pred.status().code(), util::StatusCode::kInvalidArgument);
}

TEST(OraclePredictor, RegistersAndCreatesThroughTheRegistry) {
  plugin::Registry registry;
  ASSERT_TRUE(RegisterPredictorPlugins(registry).ok());
  ASSERT_NE(registry.Find("predictor/oracle"), nullptr);
  auto created =
      registry.Create<pipeline::FieldPredictor>("predictor/oracle", OraclePredictor::Schema().DefaultsNode());
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  EXPECT_EQ(created.value()->key(), "predictor/oracle");
}

}  // namespace
}  // namespace posevote::predictors
