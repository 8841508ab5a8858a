#include "voting/synthetic_votes.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

namespace posevote::voting {

namespace {

Eigen::Vector3d RandomUnit(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  } while (v.norm() < 1e-6);
  return v.normalized();
}

}  // namespace

SyntheticVotes MakeSyntheticVotes(const SyntheticVoteOptions& options) {
  std::mt19937 rng(options.seed);
  std::uniform_real_distribution<double> box(-0.5 * options.box_size_m, 0.5 * options.box_size_m);
  std::uniform_real_distribution<double> keypoint_box(-0.5 * options.keypoint_box_size_m,
                                                      0.5 * options.keypoint_box_size_m);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const int m = options.num_points;
  const int num_fields = options.num_fields;
  const auto in_box = [&] {
    return Eigen::Vector3d(options.box_center + Eigen::Vector3d(box(rng), box(rng), box(rng)));
  };

  SyntheticVotes votes;
  votes.input.obj_id = 1;
  votes.input.offsets_have_magnitude = true;
  votes.keypoints.resize(num_fields, 3);
  for (int f = 0; f < num_fields; ++f) {
    votes.keypoints.row(f) =
        (options.box_center + Eigen::Vector3d(keypoint_box(rng), keypoint_box(rng), keypoint_box(rng))).transpose();
  }
  votes.input.points.resize(m, 3);
  for (int i = 0; i < m; ++i) votes.input.points.row(i) = in_box().transpose().cast<float>();
  votes.outlier.assign(num_fields, std::vector<bool>(m, false));
  for (int f = 0; f < num_fields; ++f) {
    Points3f offsets(m, 3);
    Eigen::VectorXf confidence(m);
    for (int i = 0; i < m; ++i) {
      Eigen::Vector3d o = votes.input.points.row(i).transpose().cast<double>() - votes.keypoints.row(f).transpose();
      const double length = o.norm();
      if (options.angular_noise_deg > 0.0 && length > 0.0) {
        Eigen::Vector3d axis;
        do {
          axis = RandomUnit(rng).cross(o);
        } while (axis.norm() < 1e-6 * length);
        axis.normalize();
        const double angle = options.angular_noise_deg * std::numbers::pi / 180.0 * normal(rng);
        o = o * std::cos(angle) + axis.cross(o) * std::sin(angle);
      }
      if (options.magnitude_noise > 0.0) o *= std::max(0.0, 1.0 + options.magnitude_noise * normal(rng));
      const bool outlier = unit(rng) < options.outlier_fraction;
      if (outlier) o = RandomUnit(rng) * length;
      votes.outlier[f][i] = outlier;
      offsets.row(i) = o.transpose().cast<float>();
      confidence[i] = static_cast<float>(outlier ? 0.5 * unit(rng) : 0.5 + 0.5 * unit(rng));
    }
    votes.input.offsets.push_back(std::move(offsets));
    if (options.with_confidences) votes.input.weights.push_back(std::move(confidence));
  }
  return votes;
}

}  // namespace posevote::voting
