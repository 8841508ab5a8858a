#include "voting_test_util.h"

#include <cmath>

#include "voting/meanshift.h"
#include "voting/ransac.h"
#include "voting/wvwv.h"

namespace posevote::voting::testing {

SyntheticVoteOptions SceneOptions(int num_points, int num_fields, double angular_noise_deg, double outlier_fraction,
                                  std::uint32_t seed, bool with_confidences) {
  SyntheticVoteOptions options;
  options.num_points = num_points;
  options.num_fields = num_fields;
  options.angular_noise_deg = angular_noise_deg;
  options.outlier_fraction = outlier_fraction;
  options.seed = seed;
  options.with_confidences = with_confidences;
  return options;
}

std::vector<VoterCase> AllVoterCases() {
  std::vector<VoterCase> cases;
  cases.push_back({"wvwv_default", [] { return WvwvVoter::Create(WvwvOptions{}).value(); }, true});
  cases.push_back({"wvwv_all",
                   [] {
                     WvwvOptions o;
                     o.top_k = 0;
                     return WvwvVoter::Create(o).value();
                   },
                   true});
  cases.push_back({"wvwv_cauchy",
                   [] {
                     WvwvOptions o;
                     o.top_k = 0;
                     o.robust.loss = RobustLoss::kCauchy;
                     return WvwvVoter::Create(o).value();
                   },
                   true});
  cases.push_back({"meanshift_blurring", [] { return MeanShiftVoter::Create(MeanShiftOptions{}).value(); }, false});
  cases.push_back({"meanshift_classic",
                   [] {
                     MeanShiftOptions o;
                     o.variant = MeanShiftVariant::kClassic;
                     o.bandwidth_m = 0.08;
                     return MeanShiftVoter::Create(o).value();
                   },
                   false});
  cases.push_back({"ransac", [] { return RansacVoter::Create(RansacOptions{}).value(); }, true});
  return cases;
}

pipeline::VoteInput SelectRows(const pipeline::VoteInput& input, const std::vector<int>& keep) {
  pipeline::VoteInput out;
  out.obj_id = input.obj_id;
  out.offsets_have_magnitude = input.offsets_have_magnitude;
  const int m = static_cast<int>(keep.size());
  out.points.resize(m, 3);
  for (int j = 0; j < m; ++j) out.points.row(j) = input.points.row(keep[j]);
  for (const Points3f& offsets : input.offsets) {
    Points3f kept(m, 3);
    for (int j = 0; j < m; ++j) kept.row(j) = offsets.row(keep[j]);
    out.offsets.push_back(std::move(kept));
  }
  for (const Eigen::VectorXf& weights : input.weights) {
    Eigen::VectorXf kept(m);
    for (int j = 0; j < m; ++j) kept[j] = weights[keep[j]];
    out.weights.push_back(std::move(kept));
  }
  return out;
}

std::vector<double> FieldErrors(const pipeline::Keypoints& keypoints, const Points3d& truth) {
  std::vector<double> errors;
  for (Eigen::Index f = 0; f < truth.rows(); ++f) errors.push_back((keypoints.positions.row(f) - truth.row(f)).norm());
  return errors;
}

double MeanFieldError(const pipeline::Keypoints& keypoints, const Points3d& truth) {
  double sum = 0;
  for (double e : FieldErrors(keypoints, truth)) sum += e;
  return sum / static_cast<double>(truth.rows());
}

bool NoNaN(const pipeline::Keypoints& keypoints) {
  if (keypoints.positions.hasNaN()) return false;
  for (double s : keypoints.spread_m) {
    if (std::isnan(s)) return false;
  }
  for (double c : keypoints.condition) {
    if (std::isnan(c)) return false;
  }
  for (const Eigen::Matrix3d& c : keypoints.covariances) {
    if (c.hasNaN()) return false;
  }
  return true;
}

}  // namespace posevote::voting::testing
