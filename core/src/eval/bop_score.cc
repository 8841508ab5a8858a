#include "posevote/eval/bop_score.h"

#include <algorithm>
#include <numeric>

#include "common.h"
#include "posevote/util/check.h"

namespace posevote::eval {

using internal::Mean;

std::vector<double> BopFractionList() {
  std::vector<double> values;
  for (int i = 0; i < 10; ++i) values.push_back(0.05 + i * 0.05);
  return values;
}

std::vector<double> BopMspdThresholds() {
  std::vector<double> values;
  for (int i = 0; i < 10; ++i) values.push_back(5.0 + i * 5.0);
  return values;
}

std::vector<int> MatchPoses(const TargetErrors& target, double threshold) {
  const std::size_t num_gt = target.gt_valid.size();
  PV_CHECK_MSG(target.errors.size() == target.scores.size(), "one error row per estimate");
  std::vector<std::size_t> order(target.scores.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return target.scores[a] > target.scores[b]; });
  std::vector<int> matched_estimate(num_gt, -1);
  for (std::size_t e : order) {
    const std::vector<double>& errors = target.errors[e];
    PV_CHECK_MSG(errors.size() == num_gt, "one error per GT instance");
    int best_gt = -1;
    double best_error = threshold;
    for (std::size_t g = 0; g < num_gt; ++g) {
      if (!target.gt_valid[g] || matched_estimate[g] >= 0) continue;
      if (errors[g] < best_error) {
        best_error = errors[g];
        best_gt = static_cast<int>(g);
      }
    }
    if (best_gt >= 0) matched_estimate[static_cast<std::size_t>(best_gt)] = static_cast<int>(e);
  }
  return matched_estimate;
}

RecallCounts CountMatches(std::span<const TargetErrors> targets, double threshold) {
  RecallCounts counts;
  for (const TargetErrors& target : targets) {
    RecallCount& object = counts.per_object[target.obj_id];
    const std::vector<int> matches = MatchPoses(target, threshold);
    for (std::size_t g = 0; g < target.gt_valid.size(); ++g) {
      if (!target.gt_valid[g]) continue;
      ++object.targets;
      ++counts.total.targets;
      if (matches[g] >= 0) {
        ++object.matched;
        ++counts.total.matched;
      }
    }
  }
  return counts;
}

AverageRecall ComputeAverageRecall(std::span<const TargetErrors> targets, std::span<const double> thresholds) {
  AverageRecall out;
  out.thresholds.assign(thresholds.begin(), thresholds.end());
  for (double threshold : thresholds) {
    const RecallCounts counts = CountMatches(targets, threshold);
    out.recalls.push_back(counts.total.recall());
    for (const auto& [obj_id, count] : counts.per_object) out.per_object_recalls[obj_id].push_back(count.recall());
  }
  out.mean = Mean(out.recalls);
  for (const auto& [obj_id, recalls] : out.per_object_recalls) out.per_object_mean[obj_id] = Mean(recalls);
  return out;
}

BopScores ComputeBopScores(std::span<const std::vector<TargetErrors>> vsd, std::span<const TargetErrors> mssd,
                           std::span<const TargetErrors> mspd) {
  BopScores scores;
  const std::vector<double> fractions = BopFractionList();
  for (const std::vector<TargetErrors>& tau_targets : vsd) {
    scores.vsd.push_back(ComputeAverageRecall(tau_targets, fractions));
  }
  scores.mssd = ComputeAverageRecall(mssd, fractions);
  scores.mspd = ComputeAverageRecall(mspd, BopMspdThresholds());

  // AR_VSD: the mean of all |τ|·|θ| recalls, which (same θ count per τ) is the mean of the per-τ means.
  std::vector<double> vsd_means;
  std::map<int, std::vector<double>> vsd_object_means;
  for (const AverageRecall& tau : scores.vsd) {
    vsd_means.push_back(tau.mean);
    for (const auto& [obj_id, mean] : tau.per_object_mean) vsd_object_means[obj_id].push_back(mean);
  }
  scores.ar_vsd = Mean(vsd_means);
  scores.ar_mssd = scores.mssd.mean;
  scores.ar_mspd = scores.mspd.mean;
  scores.ar = (scores.ar_vsd + scores.ar_mssd + scores.ar_mspd) / 3.0;

  std::map<int, bool> objects;
  for (const auto& [obj_id, mean] : scores.mssd.per_object_mean) objects[obj_id] = true;
  for (const auto& [obj_id, mean] : scores.mspd.per_object_mean) objects[obj_id] = true;
  for (const auto& [obj_id, means] : vsd_object_means) objects[obj_id] = true;
  for (const auto& [obj_id, unused] : objects) {
    BopScores::PerObject& o = scores.per_object[obj_id];
    auto find = [id = obj_id](const std::map<int, double>& m) {  // clang 14 cannot capture a structured binding
      const auto it = m.find(id);
      return it == m.end() ? 0.0 : it->second;
    };
    const auto vsd_it = vsd_object_means.find(obj_id);
    o.ar_vsd = vsd_it == vsd_object_means.end() ? 0.0 : Mean(vsd_it->second);
    o.ar_mssd = find(scores.mssd.per_object_mean);
    o.ar_mspd = find(scores.mspd.per_object_mean);
    o.ar = (o.ar_vsd + o.ar_mssd + o.ar_mspd) / 3.0;
  }
  return scores;
}

}  // namespace posevote::eval
