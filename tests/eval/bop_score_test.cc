// BOP'19 matching, recall and AR (eval/bop_score.h) on hand-computed error lists.
#include "posevote/eval/bop_score.h"

#include <gtest/gtest.h>

#include <limits>
#include <vector>

#include "eval_test_constants.h"

namespace posevote::eval {
namespace {

using testing::kInf;

TargetErrors Target(int obj_id, std::vector<bool> valid, std::vector<double> scores,
                    std::vector<std::vector<double>> errors) {
  TargetErrors t;
  t.obj_id = obj_id;
  t.gt_valid = std::move(valid);
  t.scores = std::move(scores);
  t.errors = std::move(errors);
  return t;
}

TEST(MatchPosesTest, GreedyByScoreNotOptimal) {
  // A (score 0.9) fits GT0 best and takes it; B then has only GT1, at 0.9 ≥ 0.3. The optimal
  // assignment (A→GT1, B→GT0) would match both: BOP's greedy matching does not look for it.
  const TargetErrors t = Target(1, {true, true}, {0.9, 0.5}, {{0.1, 0.2}, {0.15, 0.9}});
  EXPECT_EQ(MatchPoses(t, 0.3), (std::vector<int>{0, -1}));
  // With B scored higher, B goes first and takes GT0; A takes GT1.
  const TargetErrors swapped = Target(1, {true, true}, {0.5, 0.9}, {{0.1, 0.2}, {0.15, 0.9}});
  EXPECT_EQ(MatchPoses(swapped, 0.3), (std::vector<int>{1, 0}));
}

TEST(MatchPosesTest, ValidityStrictThresholdAndTies) {
  // An invalid GT is never matched, even when it fits best.
  EXPECT_EQ(MatchPoses(Target(1, {false, true}, {0.9}, {{0.1, 0.2}}), 0.3), (std::vector<int>{-1, 0}));
  // Strictly below the threshold.
  EXPECT_EQ(MatchPoses(Target(1, {true}, {0.9}, {{0.3}}), 0.3), (std::vector<int>{-1}));
  EXPECT_EQ(MatchPoses(Target(1, {true}, {0.9}, {{0.2999}}), 0.3), (std::vector<int>{0}));
  // Equal scores keep the given order: the first estimate takes the single GT.
  EXPECT_EQ(MatchPoses(Target(1, {true}, {0.5, 0.5}, {{0.2}, {0.1}}), 0.3), (std::vector<int>{0}));
  // Equal errors: the first GT.
  EXPECT_EQ(MatchPoses(Target(1, {true, true}, {1.0}, {{0.1, 0.1}}), 0.3), (std::vector<int>{0, -1}));
  // +∞ never matches, not even at an infinite threshold; finite errors all do.
  EXPECT_EQ(MatchPoses(Target(1, {true, true}, {1.0, 0.5}, {{kInf, 7.0}, {kInf, kInf}}), kInf),
            (std::vector<int>{-1, 0}));
  // No estimates: nothing matched.
  EXPECT_EQ(MatchPoses(Target(1, {true, true}, {}, {}), 0.3), (std::vector<int>{-1, -1}));
}

TEST(RecallTest, PooledOverTheDatasetAndPerObject) {
  // Object 1: one GT, matched. Object 2: three valid GTs (two in one image) and an invalid one, one match.
  const std::vector<TargetErrors> targets = {
      Target(1, {true}, {1.0}, {{0.01}}),
      Target(2, {true, true, false}, {1.0, 0.8}, {{0.02, 0.5, 0.01}, {0.4, 0.6, 0.01}}),
      Target(2, {true}, {}, {}),
  };
  const RecallCounts counts = CountMatches(targets, 0.1);
  EXPECT_EQ(counts.total.targets, 4);
  EXPECT_EQ(counts.total.matched, 2);
  EXPECT_DOUBLE_EQ(counts.total.recall(), 0.5);
  EXPECT_DOUBLE_EQ(counts.per_object.at(1).recall(), 1.0);
  EXPECT_DOUBLE_EQ(counts.per_object.at(2).recall(), 1.0 / 3);
  EXPECT_EQ(RecallCount{}.recall(), 0.0);
}

TEST(RecallTest, AverageRecallOverThresholds) {
  std::vector<TargetErrors> targets;
  for (double e : {0.05, 0.15, 0.25, kInf}) targets.push_back(Target(3, {true}, {1.0}, {{e}}));
  const std::vector<double> thresholds = {0.1, 0.2, 0.3};
  const AverageRecall ar = ComputeAverageRecall(targets, thresholds);
  EXPECT_EQ(ar.recalls, (std::vector<double>{0.25, 0.5, 0.75}));
  EXPECT_DOUBLE_EQ(ar.mean, 0.5);
  EXPECT_DOUBLE_EQ(ar.per_object_mean.at(3), 0.5);
}

TEST(BopScoresTest, ArIsTheMeanOfTheThreeAverageRecalls) {
  EXPECT_EQ(BopFractionList().size(), 10u);
  EXPECT_EQ(BopFractionList()[2], 0.05 + 2 * 0.05);  // numpy's arange value, 0.15000000000000002
  EXPECT_EQ(BopMspdThresholds(), (std::vector<double>{5, 10, 15, 20, 25, 30, 35, 40, 45, 50}));
  // Object 1: VSD error 0.22 at every τ (θ > 0.22: 6 of 10), MSSD 0.12 (8 of 10), MSPD 7 px
  // (9 of 10). Object 2: all errors 0 (every threshold).
  std::vector<std::vector<TargetErrors>> vsd(10);
  for (auto& tau : vsd) tau = {Target(1, {true}, {1.0}, {{0.22}}), Target(2, {true}, {1.0}, {{0.0}})};
  const std::vector<TargetErrors> mssd = {Target(1, {true}, {1.0}, {{0.12}}), Target(2, {true}, {1.0}, {{0.0}})};
  const std::vector<TargetErrors> mspd = {Target(1, {true}, {1.0}, {{7.0}}), Target(2, {true}, {1.0}, {{0.0}})};
  const BopScores s = ComputeBopScores(vsd, mssd, mspd);
  EXPECT_DOUBLE_EQ(s.per_object.at(1).ar_vsd, 0.6);
  EXPECT_DOUBLE_EQ(s.per_object.at(1).ar_mssd, 0.8);
  EXPECT_DOUBLE_EQ(s.per_object.at(1).ar_mspd, 0.9);
  EXPECT_DOUBLE_EQ(s.per_object.at(1).ar, (0.6 + 0.8 + 0.9) / 3);
  EXPECT_DOUBLE_EQ(s.per_object.at(2).ar, 1.0);
  // Pooled: two targets, so each recall is (object 1 + object 2) / 2.
  EXPECT_DOUBLE_EQ(s.ar_vsd, 0.8);
  EXPECT_DOUBLE_EQ(s.ar_mssd, 0.9);
  EXPECT_DOUBLE_EQ(s.ar_mspd, 0.95);
  EXPECT_DOUBLE_EQ(s.ar, (0.8 + 0.9 + 0.95) / 3);
  ASSERT_EQ(s.vsd.size(), 10u);
  EXPECT_EQ(s.mssd.recalls, (std::vector<double>{0.5, 0.5, 1, 1, 1, 1, 1, 1, 1, 1}));
}

}  // namespace
}  // namespace posevote::eval
