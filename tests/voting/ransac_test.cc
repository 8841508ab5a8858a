// voter/ransac: determinism, robustness, the refit and its fallbacks.
#include "voting/ransac.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>

#include "voting/synthetic_votes.h"
#include "voting/wvwv.h"
#include "voting_test_util.h"

namespace posevote::voting {
namespace {

using testing::MeanFieldError;

SyntheticVotes OutlierVotes(std::uint32_t seed) {
  const SyntheticVoteOptions options = testing::SceneOptions(1000, 9, 1.0, 0.3, seed, /*with_confidences=*/true);
  return MakeSyntheticVotes(options);
}

TEST(RansacTest, IsDeterministicForASeed) {
  const SyntheticVotes votes = OutlierVotes(51);
  auto a = RansacVoter::Create(RansacOptions{}).value()->Vote(votes.input);
  auto b = RansacVoter::Create(RansacOptions{}).value()->Vote(votes.input);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->positions, b->positions);
  EXPECT_EQ(a->inlier_counts, b->inlier_counts);
}

// 30 % random directions and 1° noise: the consensus set is the inliers, and the refit over
// them is as good as plain WVWV on the inliers alone would be (a few mm for these distances).
TEST(RansacTest, ResistsOutliers) {
  for (std::uint32_t seed : {52u, 53u, 54u}) {
    const SyntheticVotes votes = OutlierVotes(seed);
    for (int rng_seed : {0, 7}) {
      RansacOptions options;
      options.seed = rng_seed;
      auto result = RansacVoter::Create(options).value()->Vote(votes.input);
      ASSERT_TRUE(result.ok());
      EXPECT_LT(MeanFieldError(*result, votes.keypoints), 2e-3) << "seed " << seed;
      for (int f = 0; f < 9; ++f) {
        const int outliers = static_cast<int>(std::count(votes.outlier[f].begin(), votes.outlier[f].end(), true));
        EXPECT_GT(result->inlier_counts[f], (1000 - outliers) / 2) << "field " << f;
        EXPECT_TRUE(result->field_status[f].ok());
      }
    }
  }
}

// With exact votes and no outliers every vote is an inlier of the first hypothesis, so the refit
// is the WVWV solve of all votes (the same code), up to summation order.
TEST(RansacTest, RefitIsTheWvwvSolveOfTheInliers) {
  const SyntheticVoteOptions options = testing::SceneOptions(500, 9, 0.0, 0.0, 55, /*with_confidences=*/true);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  auto ransac = RansacVoter::Create(RansacOptions{}).value()->Vote(votes.input);
  WvwvOptions all;
  all.top_k = 0;
  auto wvwv = WvwvVoter::Create(all).value()->Vote(votes.input);
  ASSERT_TRUE(ransac.ok() && wvwv.ok());
  for (int f = 0; f < 9; ++f) {
    EXPECT_EQ(ransac->inlier_counts[f], 500);
    EXPECT_LT((ransac->positions.row(f) - wvwv->positions.row(f)).norm(), 1e-9);
    EXPECT_NEAR(ransac->spread_m[f], wvwv->spread_m[f], 1e-9);
    EXPECT_LT((ransac->covariances[f] - wvwv->covariances[f]).norm(), 1e-12);
  }
}

TEST(RansacTest, ParallelLinesFallBackWithAStatus) {
  const SyntheticVoteOptions options = testing::SceneOptions(50, 1, 0.0, 0.0, 56);
  SyntheticVotes votes = MakeSyntheticVotes(options);
  for (Eigen::Index i = 0; i < 50; ++i) votes.input.offsets[0].row(i) = Eigen::RowVector3f(0.1f, 0, 0);
  auto result = RansacVoter::Create(RansacOptions{}).value()->Vote(votes.input);
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->field_status[0].code(), util::StatusCode::kDegenerate);
  EXPECT_NE(result->field_status[0].message().find("hypothesis"), std::string::npos);
  EXPECT_TRUE(testing::NoNaN(*result));
}

TEST(RansacTest, InvalidOptionsAreRefusedByCreate) {
  RansacOptions options;
  options.inlier_cos = 1.5;
  auto result = RansacVoter::Create(options);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(result.status().message(), "voter/ransac.inlier_cos: 1.5 is out of range: expected a value in [0, 0.999999]");
}

}  // namespace
}  // namespace posevote::voting
