// Several instances of one object (pipeline/instances.h): MeanShift on the per-point center
// votes against blobs with known centres and membership, the modes checked as fixed points of
// the Gaussian mean-shift map computed here from its definition.
#include "posevote/pipeline/instances.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <vector>

#include "posevote/pipeline/pipeline.h"

namespace posevote::pipeline {
namespace {

struct Blobs {
  Points3d centers;
  std::vector<int> truth;  // blob index per center, −1 for an outlier
  std::vector<Eigen::Vector3d> means{{0.0, 0.0, 0.8}, {0.12, 0.0, 0.8}, {0.05, 0.10, 0.9}};
};

// Three Gaussian blobs (σ = 8 mm per axis; 300, 200 and 100 centers, 0.1 m or more apart) and
// 30 centers uniform in a 0.6 m cube around them: 630 in all, so ClusterCenters subsamples its
// seeds (every 3rd of 630 > 256).
Blobs MakeBlobs() {
  Blobs b;
  std::mt19937 rng(2113);
  std::normal_distribution<double> noise(0.0, 0.008);
  std::uniform_real_distribution<double> cube(-0.3, 0.3);
  const int sizes[3] = {300, 200, 100};
  std::vector<Eigen::Vector3d> rows;
  for (int k = 0; k < 3; ++k) {
    for (int i = 0; i < sizes[k]; ++i) {
      rows.push_back(b.means[static_cast<std::size_t>(k)] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      b.truth.push_back(k);
    }
  }
  for (int i = 0; i < 30; ++i) {
    rows.push_back(Eigen::Vector3d(0.05, 0.05, 0.85) + Eigen::Vector3d(cube(rng), cube(rng), cube(rng)));
    b.truth.push_back(-1);
  }
  // Shuffle so that the seeds' order is not the blobs'.
  std::vector<std::size_t> order(rows.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  b.centers.resize(static_cast<Eigen::Index>(rows.size()), 3);
  std::vector<int> truth(rows.size());
  for (std::size_t i = 0; i < order.size(); ++i) {
    b.centers.row(static_cast<Eigen::Index>(i)) = rows[order[i]].transpose();
    truth[i] = b.truth[order[i]];
  }
  b.truth = truth;
  return b;
}

// One step of Gaussian mean shift from x over all centers, written from its definition.
Eigen::Vector3d MeanShiftStep(const Points3d& centers, const Eigen::Vector3d& x, double h) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight = 0;
  for (Eigen::Index j = 0; j < centers.rows(); ++j) {
    const Eigen::Vector3d q = centers.row(j).transpose();
    const double w = std::exp(-0.5 * (q - x).squaredNorm() / (h * h));
    sum += w * q;
    weight += w;
  }
  return sum / weight;
}

TEST(ClusterCenters, FindsEveryBlobAndAssignsItsPoints) {
  const Blobs b = MakeBlobs();
  const double h = 0.03;
  const CenterClusters c = ClusterCenters(b.centers, h);
  ASSERT_GE(c.modes.size(), 3u);
  ASSERT_EQ(c.modes.size(), c.members.size());
  for (std::size_t k = 0; k < 3; ++k) {
    // Largest first: the blobs in size order. 3 mm: a few σ/√n of the blob's sample centre.
    EXPECT_LT((c.modes[k] - b.means[k]).norm(), 0.003) << "blob " << k;
    // A mode is a fixed point of the mean-shift map (ClusterCenters stops below 10⁻³·h).
    EXPECT_LT((MeanShiftStep(b.centers, c.modes[k], h) - c.modes[k]).norm(), 1e-3 * h) << "blob " << k;
  }
  // Every other mode is a stray outlier's: far fewer points than any blob.
  for (std::size_t k = 3; k < c.modes.size(); ++k) EXPECT_LT(c.members[k], 20);
  int total = 0;
  for (const int m : c.members) total += m;
  EXPECT_EQ(total, static_cast<int>(b.centers.rows()));
  // Each center is in its nearest mode (brute force), so every blob point is in its blob's mode.
  for (Eigen::Index j = 0; j < b.centers.rows(); ++j) {
    int nearest = -1;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < c.modes.size(); ++k) {
      const double d = (b.centers.row(j).transpose() - c.modes[k]).norm();
      if (d < best) {
        best = d;
        nearest = static_cast<int>(k);
      }
    }
    ASSERT_EQ(c.assignment[static_cast<std::size_t>(j)], nearest) << "center " << j;
    if (b.truth[static_cast<std::size_t>(j)] >= 0) {
      EXPECT_EQ(nearest, b.truth[static_cast<std::size_t>(j)]);
    }
  }
  // Member counts match the assignment.
  std::vector<int> counted(c.modes.size(), 0);
  for (const int a : c.assignment) ++counted[static_cast<std::size_t>(a)];
  EXPECT_EQ(counted, c.members);
}

TEST(ClusterCenters, NonFiniteCentersAreLeftOutAndNoneGivesNoModes) {
  EXPECT_TRUE(ClusterCenters(Points3d(0, 3), 0.01).modes.empty());
  Points3d q(4, 3);
  q << 0, 0, 1, 0.001, 0, 1, std::numeric_limits<double>::quiet_NaN(), 0, 1, 0, 0.002, 1;
  const CenterClusters c = ClusterCenters(q, 0.01);
  ASSERT_EQ(c.modes.size(), 1u);
  EXPECT_EQ(c.members[0], 3);
  EXPECT_EQ(c.assignment, (std::vector<int>{0, 0, -1, 0}));
  // Three centers within 2 mm: the mode is their kernel-weighted mean, here nearly their mean.
  EXPECT_LT((c.modes[0] - Eigen::Vector3d(0.001 / 3, 0.002 / 3, 1)).norm(), 1e-4);
}

// A prediction of object 5 with three instances (exact center offsets p − centre) and object 9
// with one: the instances' points are split exactly, largest first.
TEST(SplitByInstance, OneVoteInputPerInstance) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> cube(-0.04, 0.04);
  const std::vector<std::pair<int, Eigen::Vector3d>> instances = {
      {5, {0.0, 0.0, 0.7}}, {5, {0.15, 0.0, 0.7}}, {9, {0.0, 0.15, 0.8}}, {5, {-0.15, 0.02, 0.75}}};
  const int sizes[4] = {120, 200, 90, 60};
  FieldPrediction pred;
  pred.num_keypoints = 1;
  pred.has_center = true;
  std::vector<Eigen::Vector3d> points, keypoint_offsets, center_offsets;
  std::vector<int> truth;
  for (std::size_t k = 0; k < instances.size(); ++k) {
    for (int i = 0; i < sizes[k]; ++i) {
      const Eigen::Vector3d p = instances[k].second + Eigen::Vector3d(cube(rng), cube(rng), cube(rng));
      points.push_back(p);
      keypoint_offsets.push_back(p - instances[k].second - Eigen::Vector3d(0.01, 0, 0));
      center_offsets.push_back(p - instances[k].second);
      pred.labels.push_back(instances[k].first);
      truth.push_back(static_cast<int>(k));
    }
  }
  const int n = static_cast<int>(points.size());
  Points3f cloud(n, 3), kp(n, 3), ctr(n, 3);
  for (int i = 0; i < n; ++i) {
    cloud.row(i) = points[static_cast<std::size_t>(i)].cast<float>().transpose();
    kp.row(i) = keypoint_offsets[static_cast<std::size_t>(i)].cast<float>().transpose();
    ctr.row(i) = center_offsets[static_cast<std::size_t>(i)].cast<float>().transpose();
  }
  pred.offsets = {kp, ctr};
  const std::map<int, double> diameter{{5, 0.12}, {9, 0.12}};
  InstanceOptions options;
  options.max = 3;
  const std::vector<ObjectVotes> split = SplitByInstance(pred, cloud, diameter, options);
  // Object 5's instances by size (200, 120, 60), then object 9's.
  ASSERT_EQ(split.size(), 4u);
  const int expected_instance[4] = {1, 0, 3, 2};
  for (std::size_t s = 0; s < split.size(); ++s) {
    const int k = expected_instance[s];
    EXPECT_EQ(split[s].votes.obj_id, instances[static_cast<std::size_t>(k)].first);
    // Its center: the instance's MeanShift mode, here its true center (the offsets are exact).
    EXPECT_LT((split[s].center - instances[static_cast<std::size_t>(k)].second).norm(), 1e-5) << "input " << s;
    ASSERT_EQ(split[s].votes.num_points(), sizes[k]) << "input " << s;
    ASSERT_EQ(split[s].votes.num_fields(), 2);
    // Exactly that instance's points, with their own offsets.
    std::set<int> rows;
    for (int j = 0; j < split[s].votes.num_points(); ++j) {
      for (int i = 0; i < n; ++i) {
        if (truth[static_cast<std::size_t>(i)] == k && cloud.row(i) == split[s].votes.points.row(j) &&
            ctr.row(i) == split[s].votes.offsets[1].row(j)) {
          rows.insert(i);
        }
      }
    }
    EXPECT_EQ(static_cast<int>(rows.size()), sizes[k]) << "input " << s;
  }
  EXPECT_DOUBLE_EQ(split[0].support, 1.0);
  EXPECT_DOUBLE_EQ(split[1].support, 120.0 / 200.0);
  EXPECT_DOUBLE_EQ(split[2].support, 60.0 / 200.0);
  EXPECT_DOUBLE_EQ(split[3].support, 1.0);

  // At most 2 instances: object 5's smallest is not voted. A cluster under min_points is none.
  options.max = 2;
  EXPECT_EQ(SplitByInstance(pred, cloud, diameter, options).size(), 3u);
  options.max = 3;
  options.min_points = 100;
  EXPECT_EQ(SplitByInstance(pred, cloud, diameter, options).size(), 3u);
  // An object without a diameter (no model) is left out.
  EXPECT_EQ(SplitByInstance(pred, cloud, {{5, 0.12}}, InstanceOptions{3, 0.2, 20}).size(), 3u);
  // Without the center field: one input per object, as SplitByObject.
  FieldPrediction no_center = pred;
  no_center.has_center = false;
  no_center.num_keypoints = 2;
  EXPECT_EQ(SplitByInstance(no_center, cloud, diameter, options).size(), 2u);
}

}  // namespace
}  // namespace posevote::pipeline
