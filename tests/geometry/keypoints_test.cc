// Farthest point sampling (geometry/keypoints.h) against a brute-force reference.
#include "posevote/geometry/keypoints.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>

#include "posevote/geometry/mesh.h"
#include "posevote/synth/shapes.h"

namespace posevote::geometry {
namespace {

using synth::MakeBox;

// FPS by definition: at each step, over the points not yet chosen, the one whose distance to the
// nearest of {seed} ∪ chosen is largest (lowest index on a tie), recomputed from scratch.
std::vector<int> BruteForceFps(const Points3f& points, int k, const Eigen::Vector3d& seed) {
  std::vector<Eigen::Vector3d> chosen_positions = {seed};
  std::vector<int> chosen;
  for (int s = 0; s < k; ++s) {
    int best = -1;
    double best_distance = -1;
    for (int i = 0; i < points.rows(); ++i) {
      if (std::find(chosen.begin(), chosen.end(), i) != chosen.end()) continue;
      double nearest = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector3d& c : chosen_positions) {
        nearest = std::min(nearest, (points.row(i).cast<double>().transpose() - c).squaredNorm());
      }
      if (nearest > best_distance) {
        best = i;
        best_distance = nearest;
      }
    }
    chosen.push_back(best);
    chosen_positions.push_back(points.row(best).cast<double>().transpose());
  }
  return chosen;
}

Points3f RandomCloud(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, 0.05f);
  Points3f points(n, 3);
  for (int i = 0; i < n; ++i) points.row(i) << normal(rng), normal(rng) * 0.5f, normal(rng) + 0.01f;
  return points;
}

TEST(KeypointsTest, MatchesBruteForce) {
  for (const int n : {10, 100, 700}) {
    for (const std::uint64_t seed : {1u, 2u, 3u}) {
      const Points3f cloud = RandomCloud(n, seed);
      const int k = std::min(n, 12);
      const std::vector<int> fast = FarthestPointSampling(cloud, k).value();
      EXPECT_EQ(fast, BruteForceFps(cloud, k, BoundingBoxCenter(cloud))) << "n=" << n << " seed=" << seed;
      const Eigen::Vector3d custom_seed(0.3, -0.1, 0.2);
      EXPECT_EQ(FarthestPointSampling(cloud, k, custom_seed).value(), BruteForceFps(cloud, k, custom_seed));
    }
  }
}

TEST(KeypointsTest, FirstPickIsFarthestFromTheBoundingBoxCentre) {
  const Points3f cloud = RandomCloud(300, 9);
  const Eigen::Vector3d centre = BoundingBoxCenter(cloud);
  Eigen::Index arg = 0;
  ((cloud.cast<double>().rowwise() - centre.transpose()).rowwise().squaredNorm()).maxCoeff(&arg);
  EXPECT_EQ(FarthestPointSampling(cloud, 1).value().front(), arg);
}

TEST(KeypointsTest, DeterministicAndTiesGoToTheLowestIndex) {
  // All 8 corners of a box are equally far from its centre: the first pick is vertex 0 and the
  // eight picks are the eight corners.
  const TriangleMesh box = MakeBox(0.3, 0.2, 0.1);
  const std::vector<int> order = FarthestPointSampling(box.vertices, 8).value();
  EXPECT_EQ(order.front(), 0);
  EXPECT_EQ(std::set<int>(order.begin(), order.end()).size(), 8u);
  EXPECT_EQ(order, FarthestPointSampling(box.vertices, 8).value());
}

TEST(KeypointsTest, KeypointsOfASubdividedBoxStartAtACorner) {
  // Only the corners are at the half diagonal from the centre, so the first keypoint is one;
  // the rest follow the definition (checked against the brute force).
  const TriangleMesh box = MakeBox(0.1, 0.07, 0.035, 0.01);
  const Points3d keypoints = SelectKeypoints(box.vertices, 8).value();
  ASSERT_EQ(keypoints.rows(), 8);
  EXPECT_NEAR(std::abs(keypoints(0, 0)), 0.05, 1e-7);
  EXPECT_NEAR(std::abs(keypoints(0, 1)), 0.035, 1e-7);
  EXPECT_NEAR(std::abs(keypoints(0, 2)), 0.0175, 1e-7);
  const std::vector<int> order = BruteForceFps(box.vertices, 8, Eigen::Vector3d::Zero());
  for (int k = 0; k < 8; ++k)
    EXPECT_EQ(keypoints.row(k), box.vertices.row(order[static_cast<std::size_t>(k)]).cast<double>());
}

TEST(KeypointsTest, Errors) {
  const Points3f cloud = RandomCloud(5, 1);
  EXPECT_EQ(FarthestPointSampling(cloud, 6).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(FarthestPointSampling(cloud, -1).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_TRUE(FarthestPointSampling(cloud, 0).value().empty());
  EXPECT_EQ(FarthestPointSampling(cloud, 5).value().size(), 5u);
  Points3f bad = cloud;
  bad(2, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(FarthestPointSampling(bad, 2).status().code(), util::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace posevote::geometry
