// refiner/ceres from perturbed poses with known truth.
#include "solvers/ceres_refiner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "synthetic.h"

namespace posevote::solvers {
namespace {

using testing::Perturb;
using testing::RotationError;
using testing::TranslationError;

using testing::kDegree;
using Scene = testing::BoxScene;

// 8 keypoints + center, exact, and 3000 visible surface points of a box with 5 mm cells.
// Oblique views show three faces, so the surface alone fixes all six degrees of freedom (a
// face-on box would leave the in-plane motion to the keypoints).
Scene BoxScene(std::mt19937& rng, bool oblique = false) { return testing::MakeBoxScene(0.005f, 8, oblique, 3000, rng); }

pipeline::RefineInput KeypointInput(const Scene& s, const geometry::Rigid3d& initial) {
  pipeline::RefineInput input;
  input.cam_from_obj = initial;
  input.model_points = &s.fields;
  input.keypoints = &s.keypoints;
  input.votes = &s.votes;
  input.model = &s.model;
  return input;
}

TEST(CeresRefinerTest, ConvergesToTruthWithExactKeypoints) {
  std::mt19937 rng(21);
  for (const auto& [loss, loss_value] : {std::pair{"huber", CeresLoss::kHuber}, std::pair{"cauchy", CeresLoss::kCauchy},
                                         std::pair{"none", CeresLoss::kNone}}) {
    CeresRefinerOptions options;
    options.loss = loss_value;
    const auto refiner = CeresRefiner::Create(options).value();
    for (int trial = 0; trial < 5; ++trial) {
      const Scene s = BoxScene(rng);
      const geometry::Rigid3d initial = Perturb(s.truth, 5 * kDegree, 0.05, rng);
      const auto refined = refiner->Refine(KeypointInput(s, initial));
      ASSERT_TRUE(refined.ok()) << refined.status().ToString();
      // Zero-residual problem: Levenberg–Marquardt converges quadratically, so it stops at
      // rounding level; 1e-6 is the contract.
      EXPECT_LT(RotationError(refined->cam_from_obj, s.truth), 1e-6) << loss << " " << refined->report;
      EXPECT_LT(TranslationError(refined->cam_from_obj, s.truth), 1e-6) << loss << " " << refined->report;
      EXPECT_GT(refined->iterations, 0);
      EXPECT_NE(refined->report.find("Ceres Solver Report"), std::string::npos) << refined->report;
      EXPECT_NE(refined->report.find("9 keypoint"), std::string::npos) << refined->report;
    }
  }
}

TEST(CeresRefinerTest, RobustLossBeatsNoLossWithOutliers) {
  std::mt19937 rng(22);
  double error_none = 0, error_huber = 0, error_cauchy = 0;
  for (int trial = 0; trial < 10; ++trial) {
    Scene s = BoxScene(rng);
    testing::AddNoise(s.keypoints, 0.001, rng);
    s.keypoints.positions.row(1) += 0.05 * testing::RandomUnitVector(rng).transpose();  // two gross outliers
    s.keypoints.positions.row(6) += 0.04 * testing::RandomUnitVector(rng).transpose();
    const geometry::Rigid3d initial = Perturb(s.truth, 3 * kDegree, 0.02, rng);
    auto run = [&](CeresLoss loss) {
      CeresRefinerOptions options;
      options.loss = loss;
      const auto refined = CeresRefiner::Create(options).value()->Refine(KeypointInput(s, initial));
      EXPECT_TRUE(refined.ok()) << refined.status().ToString();
      return refined.ok() ? TranslationError(refined->cam_from_obj, s.truth) : 1.0;
    };
    error_none += run(CeresLoss::kNone);
    error_huber += run(CeresLoss::kHuber);
    error_cauchy += run(CeresLoss::kCauchy);
  }
  EXPECT_LT(error_huber, 0.8 * error_none);
  EXPECT_LT(error_cauchy, 0.5 * error_none);
}

TEST(CeresRefinerTest, CovarianceWhiteningHelpsWithAnisotropicNoise) {
  std::mt19937 rng(23);
  double error_plain = 0, error_whitened = 0;
  for (int trial = 0; trial < 10; ++trial) {
    Scene s = BoxScene(rng);
    std::normal_distribution<double> normal(0.0, 1.0);
    for (Eigen::Index f = 0; f < s.fields.rows(); ++f) {
      // Σ = R diag(10 mm, 0.5 mm, 0.5 mm)² Rᵀ with a random axis; noise drawn from it.
      const Eigen::Matrix3d axes = testing::RandomRotation(rng);
      const Eigen::Vector3d sigma(0.01, 0.0005, 0.0005);
      s.keypoints.covariances.push_back(axes * sigma.cwiseAbs2().asDiagonal() * axes.transpose());
      const Eigen::Vector3d draw(normal(rng), normal(rng), normal(rng));
      s.keypoints.positions.row(f) += (axes * sigma.asDiagonal() * draw).transpose();
    }
    const geometry::Rigid3d initial = Perturb(s.truth, 2 * kDegree, 0.01, rng);
    CeresRefinerOptions options;
    options.loss = CeresLoss::kNone;
    options.covariance_floor_m = 1e-4;
    const auto whitened = CeresRefiner::Create(options).value()->Refine(KeypointInput(s, initial));
    options.use_covariance = false;
    const auto plain = CeresRefiner::Create(options).value()->Refine(KeypointInput(s, initial));
    ASSERT_TRUE(whitened.ok() && plain.ok());
    error_whitened += TranslationError(whitened->cam_from_obj, s.truth);
    error_plain += TranslationError(plain->cam_from_obj, s.truth);
  }
  EXPECT_LT(error_whitened, 0.7 * error_plain);
}

TEST(CeresRefinerTest, PointToPlaneImprovesPerturbedPose) {
  std::mt19937 rng(24);
  for (int trial = 0; trial < 5; ++trial) {
    const Scene s = BoxScene(rng, /*oblique=*/true);
    const geometry::Rigid3d initial = Perturb(s.truth, 2 * kDegree, 0.005, rng);
    pipeline::RefineInput input = KeypointInput(s, initial);
    input.model_points = nullptr;  // the surface alone
    input.keypoints = nullptr;
    CeresRefinerOptions options;
    options.point_to_plane = true;
    const auto refined = CeresRefiner::Create(options).value()->Refine(input);
    ASSERT_TRUE(refined.ok()) << refined.status().ToString();
    // The default three correspondence searches: the first solve still sees pairs across
    // edges from the 5 mm offset, so it lands within a few tenths of a degree (measured
    // worst: 0.15°, 0.1 mm), not yet at the optimum.
    EXPECT_LT(TranslationError(refined->cam_from_obj, s.truth), 0.05 * 0.005) << refined->report;
    EXPECT_LT(RotationError(refined->cam_from_obj, s.truth), 0.1 * 2 * kDegree) << refined->report;
    EXPECT_NE(refined->report.find("point-to-plane"), std::string::npos);

    // Observed points lie exactly on the faces' planes and, near the optimum, every pair has
    // the right face (see AppendBox), so the optimum is the truth: more searches reach it up
    // to the rounding of the float kd-tree queries (measured: 1e-9 m, 5e-8 rad).
    options.outer_iterations = 10;
    const auto converged = CeresRefiner::Create(options).value()->Refine(input);
    ASSERT_TRUE(converged.ok()) << converged.status().ToString();
    EXPECT_LT(TranslationError(converged->cam_from_obj, s.truth), 1e-6) << converged->report;
    EXPECT_LT(RotationError(converged->cam_from_obj, s.truth), 1e-6) << converged->report;
  }
}

TEST(CeresRefinerTest, PointToPlaneSharpensNoisyKeypoints) {
  std::mt19937 rng(25);
  double error_keypoints = 0, error_combined = 0;
  for (int trial = 0; trial < 5; ++trial) {
    Scene s = BoxScene(rng);
    testing::AddNoise(s.keypoints, 0.004, rng);
    const geometry::Rigid3d initial = Perturb(s.truth, 2 * kDegree, 0.01, rng);
    CeresRefinerOptions options;
    const auto keypoints_only = CeresRefiner::Create(options).value()->Refine(KeypointInput(s, initial));
    options.point_to_plane = true;
    const auto combined = CeresRefiner::Create(options).value()->Refine(KeypointInput(s, initial));
    ASSERT_TRUE(keypoints_only.ok() && combined.ok());
    error_keypoints += TranslationError(keypoints_only->cam_from_obj, s.truth);
    error_combined += TranslationError(combined->cam_from_obj, s.truth);
  }
  EXPECT_LT(error_combined, 0.5 * error_keypoints);
}

TEST(CeresRefinerTest, NormalsFromModelNormalsOrEstimated) {
  std::mt19937 rng(26);
  Scene s = BoxScene(rng);
  const geometry::Rigid3d initial = Perturb(s.truth, 2 * kDegree, 0.005, rng);
  CeresRefinerOptions options;
  options.point_to_plane = true;

  pipeline::ObjectModel with_normals = s.model;  // normals given, faces dropped
  with_normals.normals = Points3f::Zero(with_normals.vertices.rows(), 3);
  for (Eigen::Index f = 0; f < with_normals.faces.rows(); ++f) {
    const Eigen::Vector3f a = with_normals.vertices.row(with_normals.faces(f, 0));
    const Eigen::Vector3f n = (Eigen::Vector3f(with_normals.vertices.row(with_normals.faces(f, 1))) - a)
                                  .cross(Eigen::Vector3f(with_normals.vertices.row(with_normals.faces(f, 2))) - a);
    for (int k = 0; k < 3; ++k) with_normals.normals.row(with_normals.faces(f, k)) = n.normalized().transpose();
  }
  with_normals.faces.resize(0, 3);

  pipeline::ObjectModel cloud_only = s.model;  // neither: PCL estimates them from the vertices
  cloud_only.faces.resize(0, 3);

  for (const pipeline::ObjectModel* model : {&with_normals, &cloud_only}) {
    pipeline::RefineInput input = KeypointInput(s, initial);
    input.model = model;
    const auto refined = CeresRefiner::Create(options).value()->Refine(input);
    ASSERT_TRUE(refined.ok()) << refined.status().ToString();
    // Estimated normals tilt within a few cells of the box's edges, hence 1 mm here.
    EXPECT_LT(TranslationError(refined->cam_from_obj, s.truth), 1e-3) << refined->report;
  }
}

TEST(CeresRefinerTest, BadInputIsAStatusNotAPose) {
  std::mt19937 rng(27);
  const Scene s = BoxScene(rng);
  const auto refiner = CeresRefiner::Create({}).value();
  const pipeline::RefineInput good = KeypointInput(s, s.truth);
  auto code = [](const util::Result<pipeline::RefineResult>& r) { return r.status().code(); };

  pipeline::RefineInput no_keypoints = good;
  no_keypoints.keypoints = nullptr;
  no_keypoints.model_points = nullptr;
  EXPECT_EQ(code(refiner->Refine(no_keypoints)), util::StatusCode::kFailedPrecondition);
  pipeline::RefineInput half = good;
  half.keypoints = nullptr;
  EXPECT_EQ(code(refiner->Refine(half)), util::StatusCode::kFailedPrecondition);

  pipeline::RefineInput bad_pose = good;
  bad_pose.cam_from_obj.rotation(0, 0) = 2;
  EXPECT_EQ(code(refiner->Refine(bad_pose)), util::StatusCode::kInvalidArgument);
  bad_pose.cam_from_obj = s.truth;
  bad_pose.cam_from_obj.translation.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(code(refiner->Refine(bad_pose)), util::StatusCode::kInvalidArgument);

  pipeline::Keypoints nan_keypoints = s.keypoints;
  nan_keypoints.positions(0, 0) = std::numeric_limits<double>::quiet_NaN();
  pipeline::RefineInput nan_input = good;
  nan_input.keypoints = &nan_keypoints;
  EXPECT_EQ(code(refiner->Refine(nan_input)), util::StatusCode::kInvalidArgument);

  pipeline::Keypoints bad_covariance = s.keypoints;
  bad_covariance.covariances.assign(9, Eigen::Matrix3d::Identity());
  bad_covariance.covariances[3] = -Eigen::Matrix3d::Identity();
  pipeline::RefineInput covariance_input = good;
  covariance_input.keypoints = &bad_covariance;
  EXPECT_EQ(code(refiner->Refine(covariance_input)), util::StatusCode::kInvalidArgument);

  pipeline::Keypoints two_left = s.keypoints;
  for (std::size_t f = 2; f < two_left.field_status.size(); ++f) two_left.field_status[f] = util::Degenerate("x");
  pipeline::RefineInput two_input = good;
  two_input.keypoints = &two_left;
  EXPECT_EQ(code(refiner->Refine(two_input)), util::StatusCode::kDegenerate);

  CeresRefinerOptions plane;
  plane.point_to_plane = true;
  pipeline::RefineInput no_model = good;
  no_model.model = nullptr;
  EXPECT_EQ(code(CeresRefiner::Create(plane).value()->Refine(no_model)), util::StatusCode::kFailedPrecondition);
  pipeline::RefineInput no_votes = good;
  no_votes.votes = nullptr;
  EXPECT_EQ(code(CeresRefiner::Create(plane).value()->Refine(no_votes)), util::StatusCode::kFailedPrecondition);
  pipeline::VoteInput nan_votes = s.votes;
  nan_votes.points(5, 2) = std::numeric_limits<float>::quiet_NaN();
  pipeline::RefineInput nan_points = good;
  nan_points.votes = &nan_votes;
  EXPECT_EQ(code(CeresRefiner::Create(plane).value()->Refine(nan_points)), util::StatusCode::kInvalidArgument);
  pipeline::ObjectModel empty_model;
  pipeline::RefineInput empty = no_keypoints;
  empty.model = &empty_model;
  EXPECT_EQ(code(CeresRefiner::Create(plane).value()->Refine(empty)), util::StatusCode::kInvalidArgument);

  pipeline::RefineInput far = no_keypoints;  // every observed point beyond max_correspondence_m
  far.cam_from_obj.translation.z() += 0.5;
  const auto too_far = CeresRefiner::Create(plane).value()->Refine(far);
  EXPECT_EQ(code(too_far), util::StatusCode::kDegenerate) << too_far.status().ToString();

  CeresRefinerOptions bad_threads;
  bad_threads.num_threads = 0;
  EXPECT_EQ(CeresRefiner::Create(bad_threads).status().message(),
            "refiner/ceres.num_threads: 0 is out of range: expected a value in [1, 256]");
}

}  // namespace
}  // namespace posevote::solvers
