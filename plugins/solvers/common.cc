#include "solvers/common.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "posevote/util/strings.h"

namespace posevote::solvers {

util::Result<std::vector<int>> UsableFields(const Points3d& model_points, const pipeline::Keypoints& keypoints) {
  const Eigen::Index num_fields = model_points.rows();
  if (keypoints.positions.rows() != num_fields) {
    return util::InvalidArgument("model points have " + std::to_string(num_fields) + " rows but keypoints have " +
                                 std::to_string(keypoints.positions.rows()));
  }
  const bool has_status = !keypoints.field_status.empty();
  if (has_status && static_cast<Eigen::Index>(keypoints.field_status.size()) != num_fields) {
    return util::InvalidArgument("keypoints have " + std::to_string(keypoints.field_status.size()) +
                                 " field statuses for " + std::to_string(num_fields) + " fields");
  }
  std::vector<int> fields;
  fields.reserve(static_cast<std::size_t>(num_fields));
  for (int f = 0; f < num_fields; ++f) {
    if (has_status && !keypoints.field_status[static_cast<std::size_t>(f)].ok()) continue;
    if (!model_points.row(f).allFinite() || !keypoints.positions.row(f).allFinite()) {
      return util::InvalidArgument("field " + std::to_string(f) +
                                   " is marked OK but its model point or keypoint is not finite");
    }
    fields.push_back(f);
  }
  return fields;
}

util::Status CheckPose(const geometry::Rigid3d& pose, std::string_view what) {
  if (!pose.rotation.allFinite() || !pose.translation.allFinite()) {
    return util::InvalidArgument(std::string(what) + " is not finite");
  }
  const double orthogonality_error =
      (pose.rotation.transpose() * pose.rotation - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthogonality_error > 1e-6 || pose.rotation.determinant() <= 0) {
    return util::InvalidArgument(std::string(what) +
                                 " has no proper rotation matrix (|RᵀR − I| = " + std::to_string(orthogonality_error) +
                                 ", det = " + std::to_string(pose.rotation.determinant()) + ")");
  }
  return util::Status::Ok();
}

std::vector<int> EvenSubsample(int total, int max_count) {
  const int count = (max_count <= 0 || total <= max_count) ? total : max_count;
  std::vector<int> indices(static_cast<std::size_t>(std::max(count, 0)));
  for (int i = 0; i < count; ++i) {
    indices[static_cast<std::size_t>(i)] = static_cast<int>(static_cast<std::int64_t>(i) * total / count);
  }
  return indices;
}

util::Result<std::vector<double>> SpreadWeights(const pipeline::Keypoints& keypoints, const std::vector<int>& fields,
                                                double floor_m) {
  const auto num_fields = static_cast<std::size_t>(keypoints.positions.rows());
  const bool has_spread = keypoints.spread_m.size() == num_fields && num_fields > 0;
  const bool has_covariance = keypoints.covariances.size() == num_fields && num_fields > 0;
  if (!has_spread && !has_covariance) {
    return util::FailedPrecondition(
        "spread weighting needs Keypoints::spread_m or Keypoints::covariances (one per field)");
  }
  std::vector<double> weights;
  weights.reserve(fields.size());
  for (int f : fields) {
    const auto i = static_cast<std::size_t>(f);
    const double variance =
        has_spread ? keypoints.spread_m[i] * keypoints.spread_m[i] : keypoints.covariances[i].trace() / 3.0;
    if (!std::isfinite(variance) || variance < 0 || (has_spread && keypoints.spread_m[i] < 0)) {
      return util::InvalidArgument("field " + std::to_string(f) + " has a negative or non-finite spread");
    }
    weights.push_back(1.0 / (variance + floor_m * floor_m));
  }
  return weights;
}

}  // namespace posevote::solvers
