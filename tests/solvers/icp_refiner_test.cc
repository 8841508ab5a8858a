// refiner/icp (PCL) on a synthetic L-shaped object with known truth.
#include "solvers/icp_refiner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "synthetic.h"

namespace posevote::solvers {
namespace {

constexpr std::pair<const char*, IcpMethod> kMethods[] = {{"point_to_point", IcpMethod::kPointToPoint},
                                                          {"point_to_plane", IcpMethod::kPointToPlane}};

using testing::Perturb;
using testing::RotationError;
using testing::TranslationError;

using testing::kDegree;

struct IcpScene {
  pipeline::ObjectModel model;
  geometry::Rigid3d truth;
  pipeline::VoteInput votes;
};

// The model is 3000 random points on the L-shape's surface (random, so that point-to-point
// ICP meets no lattice of equally good shifted matches); the observed points are those
// points posed by the truth: every source point has an exact partner and ICP's optimum is
// the truth.
IcpScene LScene(std::mt19937& rng) {
  IcpScene s;
  const pipeline::ObjectModel mesh = testing::LShapeModel(0.01f, rng);
  s.model = mesh;
  s.model.faces.resize(0, 3);
  s.model.vertices = testing::SampleSurface(mesh, geometry::Rigid3d{}, 3000, /*visible_only=*/false, rng);
  s.truth = testing::RandomPose(rng);
  s.votes.points = s.truth.Apply(s.model.vertices.cast<double>()).cast<float>();
  return s;
}

pipeline::RefineInput Input(const IcpScene& s, const geometry::Rigid3d& initial) {
  pipeline::RefineInput input;
  input.cam_from_obj = initial;
  input.votes = &s.votes;
  input.model = &s.model;
  return input;
}

TEST(IcpRefinerTest, BothMethodsRecoverSmallPerturbation) {
  for (const auto& [method_name, method_value] : kMethods) {
    const char* const method = method_name;
    std::mt19937 rng(31);
    IcpRefinerOptions options;
    options.method = method_value;
    options.max_points = 0;
    const auto refiner = IcpRefiner::Create(options).value();
    for (int trial = 0; trial < 5; ++trial) {
      const IcpScene s = LScene(rng);
      const geometry::Rigid3d initial = Perturb(s.truth, 3 * kDegree, 0.008, rng);
      const auto refined = refiner->Refine(Input(s, initial));
      ASSERT_TRUE(refined.ok()) << method << ": " << refined.status().ToString();
      // PCL iterates in float (points at ~0.7 m carry ~6e-8 m of rounding) and stops once a
      // step is below transformation_epsilon (√1e-9 m ≈ 3e-5 m): 0.1 mm and 0.01° cover both.
      EXPECT_LT(TranslationError(refined->cam_from_obj, s.truth), 1e-4) << method << ": " << refined->report;
      EXPECT_LT(RotationError(refined->cam_from_obj, s.truth), 0.01 * kDegree) << method << ": " << refined->report;
      EXPECT_GT(refined->iterations, 0);
      EXPECT_NE(refined->report.find(method), std::string::npos) << refined->report;
      EXPECT_LT(
          (refined->cam_from_obj.rotation.transpose() * refined->cam_from_obj.rotation - Eigen::Matrix3d::Identity())
              .cwiseAbs()
              .maxCoeff(),
          1e-12);
    }
  }
}

TEST(IcpRefinerTest, SubsamplingKeepsTheSameRowsOfBothClouds) {
  std::mt19937 rng(32);
  IcpRefinerOptions options;
  options.max_points = 500;
  const IcpScene s = LScene(rng);
  const auto refined = IcpRefiner::Create(options).value()->Refine(Input(s, Perturb(s.truth, 2 * kDegree, 0.005, rng)));
  ASSERT_TRUE(refined.ok()) << refined.status().ToString();
  EXPECT_NE(refined->report.find("500 source / 500 target"), std::string::npos) << refined->report;
  // Both clouds have 3000 rows here and keep the same evenly spread 500, so every pair is
  // still exact and the tolerance of the full run holds.
  EXPECT_LT(TranslationError(refined->cam_from_obj, s.truth), 1e-4) << refined->report;
  EXPECT_LT(RotationError(refined->cam_from_obj, s.truth), 0.01 * kDegree) << refined->report;
}

TEST(IcpRefinerTest, BadInputIsAStatusNotAPose) {
  std::mt19937 rng(33);
  const IcpScene s = LScene(rng);
  const auto refiner = IcpRefiner::Create({}).value();
  auto code = [](const util::Result<pipeline::RefineResult>& r) { return r.status().code(); };

  pipeline::RefineInput no_votes = Input(s, s.truth);
  no_votes.votes = nullptr;
  EXPECT_EQ(code(refiner->Refine(no_votes)), util::StatusCode::kFailedPrecondition);
  pipeline::RefineInput no_model = Input(s, s.truth);
  no_model.model = nullptr;
  EXPECT_EQ(code(refiner->Refine(no_model)), util::StatusCode::kFailedPrecondition);

  pipeline::VoteInput two_points = s.votes;
  two_points.points.conservativeResize(2, 3);
  pipeline::RefineInput few = Input(s, s.truth);
  few.votes = &two_points;
  EXPECT_EQ(code(refiner->Refine(few)), util::StatusCode::kDegenerate);

  pipeline::VoteInput nan_votes = s.votes;
  nan_votes.points(0, 0) = std::numeric_limits<float>::quiet_NaN();
  pipeline::RefineInput nan_input = Input(s, s.truth);
  nan_input.votes = &nan_votes;
  EXPECT_EQ(code(refiner->Refine(nan_input)), util::StatusCode::kInvalidArgument);

  geometry::Rigid3d far = s.truth;
  far.translation.z() += 0.5;  // no pair within max_correspondence_m
  for (const auto& [method_name, method_value] : kMethods) {
    const char* const method = method_name;
    IcpRefinerOptions options;
    options.method = method_value;
    const auto result = IcpRefiner::Create(options).value()->Refine(Input(s, far));
    EXPECT_EQ(code(result), util::StatusCode::kDegenerate) << method << ": " << result.status().ToString();
  }

  geometry::Rigid3d improper = s.truth;
  improper.rotation.col(0) *= -1;
  EXPECT_EQ(code(refiner->Refine(Input(s, improper))), util::StatusCode::kInvalidArgument);

  IcpRefinerOptions bad;
  bad.normal_neighbours = 2;
  EXPECT_EQ(IcpRefiner::Create(bad).status().message(),
            "refiner/icp.normal_neighbours: 2 is out of range: expected a value in [3, 1000]");
}

}  // namespace
}  // namespace posevote::solvers
