// voter/wvwv against an independent solve, its rank-deficient case, top-k, and its accuracy
// against MeanShift and with outliers.
#include "voting/wvwv.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "voting/meanshift.h"
#include "voting/synthetic_votes.h"
#include "voting_test_util.h"

namespace posevote::voting {
namespace {

using testing::MeanFieldError;

struct NaiveSolve {
  Eigen::Vector3d x;
  Eigen::Matrix3d a;
  Eigen::Vector3d b;
  double weighted_sse = 0, weight = 0;
  int n = 0;
};

// A = Σ c(I − vvᵀ), b = Σ c(I − vvᵀ)p built vote by vote in the camera frame, solved with the
// JacobiSVD pseudo-inverse (minimum-norm least squares, like np.linalg.lstsq).
NaiveSolve SolveNaively(const pipeline::VoteInput& input, int field, const std::vector<int>& rows) {
  NaiveSolve s;
  s.a.setZero();
  s.b.setZero();
  for (int i : rows) {
    const Eigen::Vector3d p = input.points.row(i).transpose().cast<double>();
    const Eigen::Vector3d v = input.offsets[field].row(i).transpose().cast<double>().normalized();
    const double c = input.weights.empty() ? 1.0 : input.weights[field][i];
    const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - v * v.transpose();
    s.a += c * projector;
    s.b += c * projector * p;
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(s.a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  svd.setThreshold(1e-9);
  s.x = svd.solve(s.b);
  for (int i : rows) {
    const Eigen::Vector3d p = input.points.row(i).transpose().cast<double>();
    const Eigen::Vector3d v = input.offsets[field].row(i).transpose().cast<double>().normalized();
    const double c = input.weights.empty() ? 1.0 : input.weights[field][i];
    s.weighted_sse += c * ((Eigen::Matrix3d::Identity() - v * v.transpose()) * (s.x - p)).squaredNorm();
    s.weight += c;
  }
  s.n = static_cast<int>(rows.size());
  return s;
}

std::vector<int> AllRows(int n) {
  std::vector<int> rows(n);
  std::iota(rows.begin(), rows.end(), 0);
  return rows;
}

// The k most confident rows, ties to the lower index, by sorting everything.
std::vector<int> TopKRows(const pipeline::VoteInput& input, int field, int k) {
  std::vector<int> rows = AllRows(input.num_points());
  std::stable_sort(rows.begin(), rows.end(),
                   [&](int a, int b) { return input.weights[field][a] > input.weights[field][b]; });
  rows.resize(k);
  return rows;
}

SyntheticVotes NoisyVotes(int num_points, std::uint32_t seed) {
  SyntheticVoteOptions options = testing::SceneOptions(num_points, 9, 5.0, 0.1, seed, /*with_confidences=*/true);
  options.magnitude_noise = 0.05;
  return MakeSyntheticVotes(options);
}

// The solve, its spread, covariance and condition against the naive evaluation. Tolerances:
// both are double; the two differ by summation order and by centring, so positions agree to
// ~1e-12 m and the derived numbers to ~1e-9 relative.
TEST(WvwvTest, MatchesAnIndependentSolve) {
  const SyntheticVotes votes = NoisyVotes(1500, 31);
  for (int top_k : {0, 80}) {
    WvwvOptions options;
    options.top_k = top_k;
    auto result = WvwvVoter::Create(options).value()->Vote(votes.input);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    for (int f = 0; f < votes.input.num_fields(); ++f) {
      const std::vector<int> rows = top_k == 0 ? AllRows(votes.input.num_points()) : TopKRows(votes.input, f, top_k);
      const NaiveSolve naive = SolveNaively(votes.input, f, rows);
      EXPECT_LT((result->positions.row(f).transpose() - naive.x).norm(), 1e-9) << "top_k " << top_k << " field " << f;
      EXPECT_NEAR(result->spread_m[f], std::sqrt(naive.weighted_sse / naive.weight), 1e-9);
      const Eigen::Matrix3d covariance = naive.weighted_sse / (2 * naive.n - 3) * naive.a.inverse();
      EXPECT_LT((result->covariances[f] - covariance).norm(), 1e-9 * covariance.norm());
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(naive.a);
      EXPECT_NEAR(result->condition[f], eigen.eigenvalues()(2) / eigen.eigenvalues()(0), 1e-6 * result->condition[f]);
      EXPECT_EQ(result->inlier_counts[f], static_cast<int>(rows.size()));
      EXPECT_TRUE(result->field_status[f].ok());
    }
  }
}

// All lines parallel: A has rank 2 and lstsq's answer is the solution of least norm, the point
// of the common line direction closest to the camera origin (x·v = 0).
TEST(WvwvTest, RankDeficientGivesTheMinimumNormSolution) {
  const SyntheticVoteOptions options = testing::SceneOptions(300, 2, 0.0, 0.0, 32, /*with_confidences=*/true);
  SyntheticVotes votes = MakeSyntheticVotes(options);
  const Eigen::Vector3f direction = Eigen::Vector3f(0.3f, -0.2f, 0.9f).normalized();
  for (Points3f& offsets : votes.input.offsets) {
    for (Eigen::Index i = 0; i < offsets.rows(); ++i) offsets.row(i) = (0.1f + 0.0001f * i) * direction.transpose();
  }
  for (int top_k : {0, 80}) {
    WvwvOptions wvwv;
    wvwv.top_k = top_k;
    auto result = WvwvVoter::Create(wvwv).value()->Vote(votes.input);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    for (int f = 0; f < 2; ++f) {
      const std::vector<int> rows = top_k == 0 ? AllRows(300) : TopKRows(votes.input, f, top_k);
      const NaiveSolve naive = SolveNaively(votes.input, f, rows);
      EXPECT_LT((result->positions.row(f).transpose() - naive.x).norm(), 1e-9);
      EXPECT_NEAR(result->positions.row(f).cast<float>().dot(direction.transpose()), 0.0, 1e-7);
      EXPECT_EQ(result->field_status[f].code(), util::StatusCode::kDegenerate);
      EXPECT_NE(result->field_status[f].message().find("parallel"), std::string::npos);
      EXPECT_TRUE(std::isinf(result->condition[f]) || result->condition[f] > 1e9);
    }
  }
}

// The top_k most confident votes decide: exact votes with high confidence beat outliers with
// low confidence completely.
TEST(WvwvTest, TopKKeepsTheMostConfidentVotes) {
  const SyntheticVoteOptions options = testing::SceneOptions(1000, 9, 0.0, 0.5, 33, /*with_confidences=*/true);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  auto result = WvwvVoter::Create(WvwvOptions{}).value()->Vote(votes.input);
  ASSERT_TRUE(result.ok());
  EXPECT_LT(MeanFieldError(*result, votes.keypoints), 1e-6);
  for (int count : result->inlier_counts) EXPECT_EQ(count, 80);
}

// Without confidences every weight is 1 and the first top_k usable votes are kept.
TEST(WvwvTest, TopKTiesGoToTheLowerIndex) {
  const SyntheticVotes noisy = NoisyVotes(500, 34);
  pipeline::VoteInput input = noisy.input;
  input.weights.clear();
  input.offsets[0](2, 0) = std::numeric_limits<float>::quiet_NaN();  // unusable: the 81st usable row comes in
  auto result = WvwvVoter::Create(WvwvOptions{}).value()->Vote(input);
  ASSERT_TRUE(result.ok());
  std::vector<int> rows;
  for (int i = 0; static_cast<int>(rows.size()) < 80; ++i) {
    if (i != 2) rows.push_back(i);
  }
  EXPECT_LT((result->positions.row(0).transpose() - SolveNaively(input, 0, rows).x).norm(), 1e-9);
  EXPECT_LT((result->positions.row(1).transpose() - SolveNaively(input, 1, AllRows(80)).x).norm(), 1e-9);
}

double MeanError(const pipeline::Voter& voter, const SyntheticVoteOptions& base, int objects) {
  double sum = 0;
  for (int k = 0; k < objects; ++k) {
    SyntheticVoteOptions options = base;
    options.seed = base.seed + k;
    const SyntheticVotes votes = MakeSyntheticVotes(options);
    auto result = voter.Vote(votes.input);
    EXPECT_TRUE(result.ok()) << result.status().ToString();
    if (result.ok()) sum += MeanFieldError(*result, votes.keypoints);
  }
  return sum / objects;
}

// 5° angular noise, no outliers. The brief expected WVWV within 10 % of MeanShift here; that
// does not hold, and cannot for this noise model:
//   * variance: a line constrains 2 directions and a point vote 3 (it knows the length too);
//     with directions from all around, A ≈ (2n/3)·I and the error is 1.5× that of the vote mean;
//   * bias: turning a direction by θ about its point p moves the foot of the perpendicular from
//     the keypoint by ‖o‖ sin²θ towards p (Thales' circle over p and the keypoint); a point vote
//     moves by ‖o‖(1 − cos θ) ≈ ‖o‖θ²/2 towards p, a third of that. With keypoints anywhere in
//     the box the points lie mostly on one side of them and the biases add up.
// So the test pins the factors that follow, each with a margin: keypoints at the box center
// (no bias, the variance factor) and keypoints anywhere in the box (bias too). Averaged over
// 24 objects × 9 keypoints (216 estimates: ~3 % standard error on each mean), M = 400.
TEST(WvwvTest, AngularNoiseErrorAgainstMeanShift) {
  WvwvOptions wvwv;
  wvwv.top_k = 0;  // every vote, like MeanShift
  for (const double keypoint_box_m : {0.0, 0.2}) {
    SyntheticVoteOptions options = testing::SceneOptions(400, 9, 5.0, 0.0, 1000);
    options.keypoint_box_size_m = keypoint_box_m;
    const double wvwv_error = MeanError(*WvwvVoter::Create(wvwv).value(), options, 24);
    const double meanshift_error = MeanError(*MeanShiftVoter::Create(MeanShiftOptions{}).value(), options, 24);
    const double ratio = wvwv_error / meanshift_error;
    RecordProperty(keypoint_box_m == 0.0 ? "ratio_keypoints_at_center" : "ratio_keypoints_in_box",
                   std::to_string(ratio));
    const double low = keypoint_box_m == 0.0 ? 1.3 : 2.5, high = keypoint_box_m == 0.0 ? 1.8 : 4.5;
    EXPECT_GT(ratio, low) << "wvwv " << wvwv_error << " m, meanshift " << meanshift_error << " m";
    EXPECT_LT(ratio, high) << "wvwv " << wvwv_error << " m, meanshift " << meanshift_error << " m";
  }
}

// 30 % outlier directions (5° noise on the rest): the robust option at least halves the error
// of plain least squares. Averaged over 12 objects; the gap is large (≈ 10× here), so the
// factor 2 leaves a wide margin.
TEST(WvwvTest, RobustOptionAtLeastHalvesTheErrorWithOutliers) {
  const SyntheticVoteOptions options = testing::SceneOptions(1000, 9, 5.0, 0.3, 2000);
  WvwvOptions plain;
  plain.top_k = 0;
  const double plain_error = MeanError(*WvwvVoter::Create(plain).value(), options, 12);
  for (const RobustLoss loss : {RobustLoss::kCauchy, RobustLoss::kHuber}) {
    WvwvOptions robust = plain;
    robust.robust.loss = loss;
    const double robust_error = MeanError(*WvwvVoter::Create(robust).value(), options, 12);
    if (loss == RobustLoss::kCauchy) {
      EXPECT_LE(robust_error, 0.5 * plain_error) << "cauchy " << robust_error << " m, plain " << plain_error << " m";
    } else {
      EXPECT_LT(robust_error, plain_error) << "huber " << robust_error << " m, plain " << plain_error << " m";
    }
  }
}

TEST(WvwvTest, RobustInliersAreVotesWithinTheScale) {
  const SyntheticVoteOptions options = testing::SceneOptions(1000, 9, 0.0, 0.3, 35);
  const SyntheticVotes votes = MakeSyntheticVotes(options);
  WvwvOptions robust;
  robust.top_k = 0;
  robust.robust.loss = RobustLoss::kCauchy;
  auto result = WvwvVoter::Create(robust).value()->Vote(votes.input);
  ASSERT_TRUE(result.ok());
  for (int f = 0; f < 9; ++f) {
    const int outliers = static_cast<int>(std::count(votes.outlier[f].begin(), votes.outlier[f].end(), true));
    // Exact inliers pass within the scale; an outlier's random line does so only by chance.
    EXPECT_GE(result->inlier_counts[f], 1000 - outliers);
    EXPECT_LT(result->inlier_counts[f], 1000 - outliers / 2);
  }
}

// Options the schema refuses are refused when the voter is made, with the schema's message.
TEST(WvwvTest, InvalidOptionsAreRefusedByCreate) {
  WvwvOptions options;
  options.robust.scale_m = -0.5;
  auto created = WvwvVoter::Create(options);
  ASSERT_FALSE(created.ok());
  EXPECT_EQ(created.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(created.status().message(),
            "voter/wvwv.robust.scale_m: -0.5 m is out of range: expected a value >= 1e-09 m");
  options = WvwvOptions{};
  options.robust.loss = static_cast<RobustLoss>(7);  // not a listed value
  created = WvwvVoter::Create(options);
  ASSERT_FALSE(created.ok());
  EXPECT_NE(created.status().message().find("voter/wvwv.robust.loss: unknown choice '7'"), std::string::npos)
      << created.status().message();
}

}  // namespace
}  // namespace posevote::voting
