// BOP'19 localisation scoring: greedy matching of estimates to ground-truth instances, recall
// and Average Recall, as bop_toolkit's eval_calc_scores.py, pose_matching.py and score.py
// define them (docs/references.md §8.3).
//
// The unit of work is one target: an (image, object) pair of test_targets_bop19.json. Its
// estimates are the top inst_count estimates of that object in that image, by decreasing
// score; its GT instances are every instance of the object in the image, of which the
// inst_count most visible are "valid" (eval_calc_scores with visib_gt_min = −1). The errors are
// already normalised the way the thresholds expect (MSSD and ADD-type errors ÷ diameter, MSPD
// × 640 / image width, VSD as is).
//
// Thread-safety: pure functions.
#pragma once

#include <map>
#include <span>
#include <vector>

namespace posevote::eval {

// One target's errors for one error function (for VSD: one τ).
struct TargetErrors {
  int scene_id = 0;
  int im_id = 0;
  int obj_id = 0;
  std::vector<bool> gt_valid;               // per GT instance of the object in the image
  std::vector<double> scores;               // per estimate
  std::vector<std::vector<double>> errors;  // [estimate][GT instance]; +∞ for "no match possible"
};

// bop_toolkit's match_poses: the estimates are visited by decreasing score (a stable sort, so
// equal scores keep their order); each takes, among the valid GT instances not yet matched,
// the one with the lowest error strictly below `threshold` (the first such on ties). Returns
// one entry per GT instance: the index of the matched estimate, or −1. The errors must have
// one row per score and one column per gt_valid entry (PV_CHECK).
std::vector<int> MatchPoses(const TargetErrors& target, double threshold);

// Matched valid GT instances and targets (= valid GT instances), in total and per object.
struct RecallCount {
  int matched = 0;
  int targets = 0;
  double recall() const { return targets > 0 ? static_cast<double>(matched) / targets : 0.0; }
};
struct RecallCounts {
  RecallCount total;
  std::map<int, RecallCount> per_object;  // every obj_id of the targets
};

// Matches every target at `threshold` and counts (score.calc_localization_scores, n_top = −1:
// recall = #matched valid GTs / #valid GTs, pooled over the dataset; 0 when there are none).
RecallCounts CountMatches(std::span<const TargetErrors> targets, double threshold);

// The recall at each threshold, and its mean (the AR of one error function; for VSD, of one τ).
// Per object: the mean over thresholds of that object's recall.
struct AverageRecall {
  std::vector<double> thresholds;
  std::vector<double> recalls;  // pooled, one per threshold
  std::map<int, std::vector<double>> per_object_recalls;
  double mean = 0;  // mean of `recalls`
  std::map<int, double> per_object_mean;
};
AverageRecall ComputeAverageRecall(std::span<const TargetErrors> targets, std::span<const double> thresholds);

// The ten values {0.05, 0.10, …, 0.50} as bop_toolkit gets them from np.arange(0.05, 0.51, 0.05),
// i.e. 0.05 + i·0.05 in double (0.15000000000000002, 0.35000000000000003, ...): the VSD τ list
// and the VSD and MSSD correctness thresholds θ.
std::vector<double> BopFractionList();

// MSPD correctness thresholds: {5, 10, …, 50} px (np.arange(5, 51, 5)).
std::vector<double> BopMspdThresholds();

// The BOP'19 dataset score: AR_VSD = mean over τ and θ of the recalls (= the mean of the per-τ
// means), AR_MSSD and AR_MSPD the means over their thresholds, AR = their mean. Per object the
// same with per-object recalls.
struct BopScores {
  std::vector<AverageRecall> vsd;  // one per τ, thresholds θ ∈ BopFractionList()
  AverageRecall mssd;              // θ ∈ BopFractionList() (fractions of the diameter)
  AverageRecall mspd;              // θ ∈ BopMspdThresholds() (px at 640 width)
  double ar_vsd = 0, ar_mssd = 0, ar_mspd = 0, ar = 0;
  struct PerObject {
    double ar_vsd = 0, ar_mssd = 0, ar_mspd = 0, ar = 0;
  };
  std::map<int, PerObject> per_object;
};
// `vsd` holds one target list per τ (all with the same targets). Thresholds are the BOP'19 ones.
BopScores ComputeBopScores(std::span<const std::vector<TargetErrors>> vsd, std::span<const TargetErrors> mssd,
                           std::span<const TargetErrors> mspd);

}  // namespace posevote::eval
