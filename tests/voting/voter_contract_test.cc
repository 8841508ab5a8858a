// The contract every voter of the family keeps (pipeline/interfaces.h, voting/vote_input.h):
// exact recovery without noise, statuses instead of NaNs or crashes on degenerate input,
// unusable votes skipped, thread-safe and ISA-independent results.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <span>
#include <thread>
#include <vector>

#include "posevote/util/cpu.h"
#include "voting/synthetic_votes.h"
#include "voting_test_util.h"

namespace posevote::voting {

using util::LimitSimdLevel;
using util::SimdLevel;
using util::SupportedSimdLevel;
namespace {

using testing::AllVoterCases;
using testing::FieldErrors;
using testing::NoNaN;
using testing::SelectRows;
using testing::VoterCase;
using util::StatusCode;

class VoterContractTest : public ::testing::TestWithParam<VoterCase> {
 protected:
  std::unique_ptr<pipeline::Voter> voter_ = GetParam().make();
};

SyntheticVoteOptions Exact(int num_points, std::uint32_t seed, bool with_confidences = false) {
  return testing::SceneOptions(num_points, 9, 0.0, 0.0, seed, with_confidences);
}

// Without noise every vote passes through (or lands on) its keypoint, so every voter must
// return it up to float rounding of the inputs (offsets and points are float: ~1e-8 m).
TEST_P(VoterContractTest, ZeroNoiseRecoversEveryKeypoint) {
  for (bool confidences : {false, true}) {
    const SyntheticVotes votes = MakeSyntheticVotes(Exact(400, 11, confidences));
    auto result = voter_->Vote(votes.input);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    for (int f = 0; f < 9; ++f) {
      EXPECT_TRUE(result->field_status[f].ok()) << result->field_status[f].ToString();
      EXPECT_LT(FieldErrors(*result, votes.keypoints)[f], 1e-6) << "field " << f << " confidences " << confidences;
    }
  }
}

TEST_P(VoterContractTest, AllLinesParallelGiveAStatusNotANaN) {
  SyntheticVotes votes = MakeSyntheticVotes(Exact(200, 12));
  for (Points3f& offsets : votes.input.offsets) {
    for (Eigen::Index i = 0; i < offsets.rows(); ++i) offsets.row(i) = Eigen::RowVector3f(0, 0, 0.05f + 0.001f * i);
  }
  auto result = voter_->Vote(votes.input);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_TRUE(NoNaN(*result));
  if (GetParam().line_voter) {
    for (const util::Status& status : result->field_status) {
      EXPECT_EQ(status.code(), StatusCode::kDegenerate);
      EXPECT_FALSE(status.message().empty());
    }
  }
}

TEST_P(VoterContractTest, SinglePointGivesAStatusNotANaN) {
  const SyntheticVotes votes = MakeSyntheticVotes(Exact(1, 13));
  auto result = voter_->Vote(votes.input);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_TRUE(NoNaN(*result));
  for (const util::Status& status : result->field_status) {
    EXPECT_EQ(status.code(), StatusCode::kDegenerate);
    EXPECT_FALSE(status.message().empty());
  }
}

TEST_P(VoterContractTest, ZeroWeightsFailWithAMessage) {
  const SyntheticVoteOptions options = Exact(100, 14, /*with_confidences=*/true);
  SyntheticVotes votes = MakeSyntheticVotes(options);
  for (Eigen::VectorXf& w : votes.input.weights) w.setZero();
  auto result = voter_->Vote(votes.input);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(result.status().message().find("no field could be voted"), std::string::npos);
}

TEST_P(VoterContractTest, OneFieldWithoutUsableVotesIsReportedPerField) {
  const SyntheticVoteOptions options = Exact(100, 15, /*with_confidences=*/true);
  SyntheticVotes votes = MakeSyntheticVotes(options);
  votes.input.weights[3].setZero();
  auto result = voter_->Vote(votes.input);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  EXPECT_EQ(result->field_status[3].code(), StatusCode::kDegenerate);
  EXPECT_NE(result->field_status[3].message().find("field 3"), std::string::npos);
  EXPECT_TRUE(result->field_status[2].ok());
  EXPECT_TRUE(NoNaN(*result));
}

// NaN/inf in offsets or points, zero weights and zero offsets (line voters) each cost one vote:
// the result equals that of the input without those votes (up to summation order).
TEST_P(VoterContractTest, UnusableVotesAreSkipped) {
  SyntheticVotes votes = MakeSyntheticVotes(testing::SceneOptions(300, 9, 3.0, 0.1, 16, true));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<int> keep;
  for (int i = 0; i < votes.input.num_points(); ++i) {
    switch (i % 10) {
      case 1:
        votes.input.points(i, 0) = nan;
        break;
      case 4:
        votes.input.points(i, 2) = -inf;
        break;
      default:
        keep.push_back(i);
        continue;
    }
  }
  // Per-field damage on rows that are otherwise kept would change what the clean input is, so
  // damage every field of the same rows: offsets NaN / inf, weight 0 or NaN.
  std::vector<int> clean;
  for (int i : keep) {
    const int kind = i % 10;
    if (kind == 2 || kind == 5 || kind == 7) {
      for (int f = 0; f < votes.input.num_fields(); ++f) {
        if (kind == 2) votes.input.offsets[f](i, 1) = nan;
        if (kind == 5) votes.input.offsets[f](i, 0) = inf;
        if (kind == 7) votes.input.weights[f][i] = (f % 2 == 0) ? 0.0f : nan;
      }
    } else {
      clean.push_back(i);
    }
  }
  auto damaged = voter_->Vote(votes.input);
  auto reference = voter_->Vote(SelectRows(votes.input, clean));
  ASSERT_TRUE(damaged.ok()) << damaged.status().ToString();
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  EXPECT_TRUE(NoNaN(*damaged));
  for (int f = 0; f < votes.input.num_fields(); ++f) {
    EXPECT_LT((damaged->positions.row(f) - reference->positions.row(f)).norm(), 1e-9) << "field " << f;
    EXPECT_EQ(damaged->inlier_counts[f], reference->inlier_counts[f]) << "field " << f;
  }
}

TEST_P(VoterContractTest, AllVotesNaNFail) {
  SyntheticVotes votes = MakeSyntheticVotes(Exact(50, 17));
  votes.input.points.setConstant(std::numeric_limits<float>::quiet_NaN());
  auto result = voter_->Vote(votes.input);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate);
}

TEST_P(VoterContractTest, EmptyObjectFailsWithAMessage) {
  const SyntheticVotes votes = MakeSyntheticVotes(Exact(0, 18));
  auto result = voter_->Vote(votes.input);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kDegenerate);
  EXPECT_NE(result.status().message().find("no points"), std::string::npos);
}

TEST_P(VoterContractTest, MismatchedSizesAreInvalidArguments) {
  const SyntheticVoteOptions options = Exact(20, 19, /*with_confidences=*/true);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  pipeline::VoteInput short_offsets = votes.input;
  short_offsets.offsets[2].conservativeResize(19, 3);
  pipeline::VoteInput short_weights = votes.input;
  short_weights.weights[1].conservativeResize(5);
  pipeline::VoteInput missing_weights = votes.input;
  missing_weights.weights.pop_back();
  pipeline::VoteInput no_fields = votes.input;
  no_fields.offsets.clear();
  no_fields.weights.clear();
  for (const pipeline::VoteInput* input : {&short_offsets, &short_weights, &missing_weights, &no_fields}) {
    auto result = voter_->Vote(*input);
    ASSERT_FALSE(result.ok());
    EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument) << result.status().ToString();
  }
}

// The same votes viewed in memory the VoteInput does not own (pipeline::VoteView: numpy's
// (F, M, 3) / (F, M) arrays through the Python binding) vote exactly as the owned ones.
pipeline::VoteInput ViewOf(const pipeline::VoteInput& owned, std::vector<float>& offsets, std::vector<float>& weights) {
  const int m = owned.num_points(), fields = owned.num_fields();
  offsets.clear();
  weights.clear();
  for (int f = 0; f < fields; ++f) {
    offsets.insert(offsets.end(), owned.offsets[f].data(), owned.offsets[f].data() + 3 * m);
    if (!owned.weights.empty()) weights.insert(weights.end(), owned.weights[f].data(), owned.weights[f].data() + m);
  }
  pipeline::VoteInput view;
  view.obj_id = owned.obj_id;
  view.offsets_have_magnitude = owned.offsets_have_magnitude;
  view.view.points = std::span<const float>(owned.points.data(), 3 * static_cast<std::size_t>(m));
  for (int f = 0; f < fields; ++f) {
    view.view.offsets.emplace_back(offsets.data() + 3 * static_cast<std::size_t>(f) * m, 3 * static_cast<std::size_t>(m));
    if (!weights.empty()) view.view.weights.emplace_back(weights.data() + static_cast<std::size_t>(f) * m, m);
  }
  return view;
}

TEST_P(VoterContractTest, AViewOfTheVotesVotesExactlyAsTheOwnedVotes) {
  for (bool confidences : {false, true}) {
    SyntheticVotes votes = MakeSyntheticVotes(testing::SceneOptions(300, 9, 5.0, 0.2, 22, confidences));
    votes.input.offsets[4](7, 1) = std::numeric_limits<float>::quiet_NaN();  // skipped alike
    std::vector<float> offsets, weights;
    const pipeline::VoteInput view = ViewOf(votes.input, offsets, weights);
    ASSERT_TRUE(view.is_view());
    EXPECT_EQ(view.num_points(), 300);
    EXPECT_EQ(view.num_fields(), 9);
    EXPECT_EQ(view.has_weights(), confidences);
    auto owned_result = voter_->Vote(votes.input);
    auto view_result = voter_->Vote(view);
    ASSERT_TRUE(owned_result.ok()) << owned_result.status().ToString();
    ASSERT_TRUE(view_result.ok()) << view_result.status().ToString();
    EXPECT_EQ(view_result->positions, owned_result->positions) << "confidences " << confidences;
    EXPECT_EQ(view_result->spread_m, owned_result->spread_m);
    EXPECT_EQ(view_result->inlier_counts, owned_result->inlier_counts);
    EXPECT_EQ(view_result->condition, owned_result->condition);
    ASSERT_EQ(view_result->covariances.size(), owned_result->covariances.size());
    for (std::size_t f = 0; f < view_result->covariances.size(); ++f) {
      EXPECT_EQ(view_result->covariances[f], owned_result->covariances[f]) << "field " << f;
    }
  }
}

TEST_P(VoterContractTest, BadViewsAreInvalidArguments) {
  const SyntheticVotes votes = MakeSyntheticVotes(Exact(20, 23, /*with_confidences=*/true));
  std::vector<float> offsets, weights;
  const pipeline::VoteInput good = ViewOf(votes.input, offsets, weights);
  ASSERT_TRUE(voter_->Vote(good).ok());
  pipeline::VoteInput short_offsets = good;
  short_offsets.view.offsets[2] = short_offsets.view.offsets[2].first(57);
  pipeline::VoteInput short_weights = good;
  short_weights.view.weights[1] = short_weights.view.weights[1].first(5);
  pipeline::VoteInput missing_weights = good;
  missing_weights.view.weights.pop_back();
  pipeline::VoteInput ragged_points = good;
  ragged_points.view.points = ragged_points.view.points.first(59);
  pipeline::VoteInput owned_too = good;
  owned_too.weights = votes.input.weights;
  const struct {
    const pipeline::VoteInput* input;
    std::string message;
  } cases[] = {{&short_offsets, "offsets[2] has 19 rows for 20 points"},
               {&short_weights, "weights[1] has 5 entries for 20 points"},
               {&missing_weights, "8 weight vectors for 9 fields"},
               {&ragged_points, "the viewed points have 59 floats, not 3 per point"},
               {&owned_too, "both owned votes and a view of votes"}};
  for (const auto& c : cases) {
    auto result = voter_->Vote(*c.input);
    ASSERT_FALSE(result.ok()) << c.message;
    EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument) << result.status().ToString();
    EXPECT_NE(result.status().message().find(c.message), std::string::npos) << result.status().ToString();
  }
}

TEST_P(VoterContractTest, ConcurrentVotesAgree) {
  const SyntheticVotes votes = MakeSyntheticVotes(testing::SceneOptions(300, 9, 5.0, 0.2, 20, true));
  auto alone = voter_->Vote(votes.input);
  ASSERT_TRUE(alone.ok());
  pipeline::Keypoints results[2];
  std::thread threads[2];
  for (int t = 0; t < 2; ++t) {
    threads[t] = std::thread([&, t] { results[t] = *voter_->Vote(votes.input); });
  }
  for (std::thread& thread : threads) thread.join();
  for (const pipeline::Keypoints& result : results) EXPECT_EQ(result.positions, alone->positions);
}

// Every instruction-set build (cpu.h) computes the same sums up to their summation order (line
// voters, double: 1e-9 m) or the same single-precision kernel up to FMA contraction (MeanShift:
// the 1e-6 m it promises against a double evaluation).
TEST_P(VoterContractTest, EverySimdLevelAgrees) {
  const double tolerance = GetParam().line_voter ? 1e-9 : 1e-6;
  const SyntheticVotes votes = MakeSyntheticVotes(testing::SceneOptions(500, 9, 5.0, 0.2, 21, true));
  auto best = voter_->Vote(votes.input);
  ASSERT_TRUE(best.ok());
  for (int level = 0; level <= static_cast<int>(SupportedSimdLevel()); ++level) {
    LimitSimdLevel(static_cast<SimdLevel>(level));
    auto result = voter_->Vote(votes.input);
    ASSERT_TRUE(result.ok());
    for (int f = 0; f < votes.input.num_fields(); ++f) {
      EXPECT_LT((result->positions.row(f) - best->positions.row(f)).norm(), tolerance) << "level " << level;
      EXPECT_EQ(result->inlier_counts[f], best->inlier_counts[f]) << "level " << level << " field " << f;
    }
  }
  LimitSimdLevel(SimdLevel::kAvx512);
}

INSTANTIATE_TEST_SUITE_P(Voters, VoterContractTest, ::testing::ValuesIn(AllVoterCases()),
                         [](const ::testing::TestParamInfo<VoterCase>& param_info) { return param_info.param.name; });

}  // namespace
}  // namespace posevote::voting
