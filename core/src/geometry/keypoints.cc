#include "posevote/geometry/keypoints.h"

#include <string>

#include "posevote/geometry/mesh.h"

namespace posevote::geometry {

util::Result<std::vector<int>> FarthestPointSampling(const Points3f& points, int num_samples,
                                                     const Eigen::Vector3d& seed_point) {
  const Eigen::Index n = points.rows();
  if (num_samples < 0) return util::InvalidArgument("num_samples must be non-negative");
  if (num_samples > n) {
    return util::InvalidArgument("cannot pick " + std::to_string(num_samples) + " farthest points from " +
                                 std::to_string(n) + " points");
  }
  if (!points.allFinite() || !seed_point.allFinite()) return util::InvalidArgument("points must be finite");
  const Points3d p = points.cast<double>();
  Eigen::VectorXd min_sq = (p.rowwise() - seed_point.transpose()).rowwise().squaredNorm();
  std::vector<bool> selected(static_cast<std::size_t>(n), false);
  std::vector<int> order;
  order.reserve(static_cast<std::size_t>(num_samples));
  for (int s = 0; s < num_samples; ++s) {
    // Strict '>' keeps the lowest index on a tie, as the reference's find_max_dist_idx does.
    Eigen::Index best = -1;
    double best_sq = -1;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (!selected[static_cast<std::size_t>(i)] && min_sq[i] > best_sq) {
        best = i;
        best_sq = min_sq[i];
      }
    }
    selected[static_cast<std::size_t>(best)] = true;
    order.push_back(static_cast<int>(best));
    min_sq = min_sq.cwiseMin((p.rowwise() - p.row(best)).rowwise().squaredNorm());
  }
  return order;
}

util::Result<std::vector<int>> FarthestPointSampling(const Points3f& points, int num_samples) {
  return FarthestPointSampling(points, num_samples, BoundingBoxCenter(points));
}

util::Result<Points3d> SelectKeypoints(const Points3f& points, int num_keypoints) {
  util::Result<std::vector<int>> order = FarthestPointSampling(points, num_keypoints);
  if (!order.ok()) return order.status();
  Points3d keypoints(num_keypoints, 3);
  for (int k = 0; k < num_keypoints; ++k) keypoints.row(k) = points.row((*order)[k]).cast<double>();
  return keypoints;
}

}  // namespace posevote::geometry
