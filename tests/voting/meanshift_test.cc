// voter/meanshift against a straightforward O(N²) evaluation of its definition, both variants.
#include "voting/meanshift.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

#include "voting/synthetic_votes.h"
#include "voting_test_util.h"

namespace posevote::voting {
namespace {

struct ReferenceMode {
  Eigen::Vector3d mode;
  int inliers = 0;
};

// The reference code's definition (docs/references.md §3.1), line by line, in double: Gaussian kernel with
// its normalisation, C ← A, updates until the largest move is < 1e-3·h (at most max_iterations
// updates), neighbour counts among C (blurring) or A (classic), first index of the maximum.
ReferenceMode ReferenceMeanShift(const std::vector<Eigen::Vector3d>& votes, double h, int max_iterations,
                                 bool blurring) {
  const int n = static_cast<int>(votes.size());
  const auto kernel = [h](double distance) {
    return std::exp(-0.5 * (distance / h) * (distance / h)) / (h * std::sqrt(2 * std::numbers::pi));
  };
  std::vector<Eigen::Vector3d> modes = votes;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    std::vector<Eigen::Vector3d> next(n);
    double largest_move = 0;
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double weight = 0;
      for (int j = 0; j < n; ++j) {
        const Eigen::Vector3d& x = blurring ? modes[j] : votes[j];
        const double w = kernel((modes[i] - x).norm());
        sum += w * x;
        weight += w;
      }
      next[i] = sum / weight;
      largest_move = std::max(largest_move, (next[i] - modes[i]).norm());
    }
    modes = next;
    if (largest_move < 1e-3 * h) break;
  }
  const std::vector<Eigen::Vector3d>& support = blurring ? modes : votes;
  ReferenceMode best;
  int best_index = 0;
  for (int i = 0; i < n; ++i) {
    int count = 0;
    for (int j = 0; j < n; ++j) count += (support[i] - support[j]).squaredNorm() < h * h ? 1 : 0;
    if (count > best.inliers) {
      best.inliers = count;
      best_index = i;
    }
  }
  best.mode = modes[best_index];
  return best;
}

std::vector<Eigen::Vector3d> PointVotes(const pipeline::VoteInput& input, int field) {
  std::vector<Eigen::Vector3d> votes;
  for (int i = 0; i < input.num_points(); ++i) {
    votes.push_back(input.points.row(i).transpose().cast<double>() -
                    input.offsets[field].row(i).transpose().cast<double>());
  }
  return votes;
}

MeanShiftOptions Variant(const char* variant, double bandwidth_m) {
  MeanShiftOptions options;
  options.variant = std::string(variant) == "classic" ? MeanShiftVariant::kClassic : MeanShiftVariant::kBlurring;
  options.bandwidth_m = bandwidth_m;
  return options;
}

// Noisy votes with outliers, so that modes wander for many iterations and outliers form small
// clusters of their own. 1e-6 m: the voter's kernel is single precision (~1e-8 m per update).
TEST(MeanShiftTest, EqualsTheQuadraticReferenceBothVariants) {
  SyntheticVoteOptions options = testing::SceneOptions(180, 3, 8.0, 0.2, 41);
  options.magnitude_noise = 0.1;
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  for (const auto& [variant, h] : {std::pair{"blurring", 0.04}, std::pair{"classic", 0.08}}) {
    const bool blurring = std::string(variant) == "blurring";
    auto result = MeanShiftVoter::Create(Variant(variant, h)).value()->Vote(votes.input);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    for (int f = 0; f < options.num_fields; ++f) {
      const ReferenceMode reference = ReferenceMeanShift(PointVotes(votes.input, f), h, 300, blurring);
      EXPECT_LT((result->positions.row(f).transpose() - reference.mode).norm(), 1e-6) << variant << " field " << f;
      EXPECT_EQ(result->inlier_counts[f], reference.inliers) << variant << " field " << f;
    }
  }
}

TEST(MeanShiftTest, IterationCapMatchesTheReference) {
  const SyntheticVoteOptions options = testing::SceneOptions(120, 2, 10.0, 0.3, 42);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  for (const char* variant : {"blurring", "classic"}) {
    for (int cap : {1, 2, 5}) {
      MeanShiftOptions ms = Variant(variant, 0.04);
      ms.max_iterations = cap;
      auto result = MeanShiftVoter::Create(ms).value()->Vote(votes.input);
      ASSERT_TRUE(result.ok());
      for (int f = 0; f < 2; ++f) {
        const ReferenceMode reference =
            ReferenceMeanShift(PointVotes(votes.input, f), 0.04, cap, std::string(variant) == "blurring");
        EXPECT_LT((result->positions.row(f).transpose() - reference.mode).norm(), 1e-6) << variant << " cap " << cap;
      }
    }
  }
}

// Two clusters with the same count (mirror images, 0.5 m apart): the first index wins, i.e.
// the cluster that holds vote 0.
TEST(MeanShiftTest, TiesGoToTheFirstIndex) {
  const Eigen::Vector3d left(-0.25, 0.0, 1.0), right(0.25, 0.0, 1.0);
  const Eigen::Vector3d spread[5] = {{0, 0, 0}, {0.01, 0, 0}, {0, 0.01, 0}, {0, 0, 0.01}, {-0.01, -0.01, 0}};
  for (bool right_first : {true, false}) {
    pipeline::VoteInput input;
    input.points.resize(10, 3);
    Points3f offsets(10, 3);
    for (int k = 0; k < 10; ++k) {
      const bool is_right = (k < 5) == right_first;
      const Eigen::Vector3d vote = (is_right ? right : left) + (is_right ? 1.0 : -1.0) * spread[k % 5];
      const Eigen::Vector3d point = vote + Eigen::Vector3d(0.02, 0.03, -0.05);
      input.points.row(k) = point.transpose().cast<float>();
      offsets.row(k) = (point - vote).transpose().cast<float>();
    }
    input.offsets.push_back(offsets);
    for (const char* variant : {"blurring", "classic"}) {
      auto result = MeanShiftVoter::Create(Variant(variant, 0.04)).value()->Vote(input);
      ASSERT_TRUE(result.ok());
      const ReferenceMode reference =
          ReferenceMeanShift(PointVotes(input, 0), 0.04, 300, std::string(variant) == "blurring");
      EXPECT_LT((result->positions.row(0).transpose() - reference.mode).norm(), 1e-6) << variant;
      const Eigen::Vector3d expected_cluster = right_first ? right : left;
      EXPECT_LT((result->positions.row(0).transpose() - expected_cluster).norm(), 0.02) << variant;
      EXPECT_EQ(result->inlier_counts[0], 5);
    }
  }
}

// Thread count changes only which thread computes a row, never the arithmetic.
TEST(MeanShiftTest, ThreadCountDoesNotChangeTheResult) {
  const SyntheticVoteOptions options = testing::SceneOptions(1500, 2, 5.0, 0.1, 43);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  for (const char* variant : {"blurring", "classic"}) {
    MeanShiftOptions one = Variant(variant, 0.04), two = one;
    one.threads = 1;
    two.threads = 2;
    auto a = MeanShiftVoter::Create(one).value()->Vote(votes.input);
    auto b = MeanShiftVoter::Create(two).value()->Vote(votes.input);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->positions, b->positions) << variant;
    EXPECT_EQ(a->inlier_counts, b->inlier_counts) << variant;
  }
}

TEST(MeanShiftTest, ConfidencesDoNotWeightTheVotes) {
  const SyntheticVoteOptions options = testing::SceneOptions(300, 2, 5.0, 0.0, 44, /*with_confidences=*/true);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  pipeline::VoteInput unweighted = votes.input;
  unweighted.weights.clear();
  auto a = MeanShiftVoter::Create(MeanShiftOptions{}).value()->Vote(votes.input);
  auto b = MeanShiftVoter::Create(MeanShiftOptions{}).value()->Vote(unweighted);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->positions, b->positions);
}

TEST(MeanShiftTest, SpreadIsTheRmsDistanceOfTheInliers) {
  const SyntheticVoteOptions options = testing::SceneOptions(200, 1, 5.0, 0.0, 45);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  auto result = MeanShiftVoter::Create(MeanShiftOptions{}).value()->Vote(votes.input);
  ASSERT_TRUE(result.ok());
  const std::vector<Eigen::Vector3d> points = PointVotes(votes.input, 0);
  const Eigen::Vector3d mode = result->positions.row(0).transpose();
  // All modes collapse onto one within h, so every vote is an inlier here.
  ASSERT_EQ(result->inlier_counts[0], 200);
  double sum2 = 0;
  for (const Eigen::Vector3d& p : points) sum2 += (p - mode).squaredNorm();
  EXPECT_NEAR(result->spread_m[0], std::sqrt(sum2 / 200), 1e-9);
  EXPECT_TRUE(result->covariances.empty());
}

TEST(MeanShiftTest, NeedsOffsetMagnitudes) {
  const SyntheticVoteOptions options = testing::SceneOptions(10, 9, 0.0, 0.0, 0);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  pipeline::VoteInput directions = votes.input;
  directions.offsets_have_magnitude = false;
  auto result = MeanShiftVoter::Create(MeanShiftOptions{}).value()->Vote(directions);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), util::StatusCode::kFailedPrecondition);
}

TEST(MeanShiftTest, InvalidOptionsAreRefusedByCreate) {
  MeanShiftOptions bad;
  bad.bandwidth_m = 0.0;
  auto result = MeanShiftVoter::Create(bad);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(),
            "voter/meanshift.bandwidth_m: 0.0 m is out of range: expected a value >= 1e-06 m");
}

}  // namespace
}  // namespace posevote::voting
