#include "posevote/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>
#include <numbers>
#include <vector>

#include "posevote/util/check.h"

namespace posevote::eval {
namespace {

// nanoflann's dataset interface over the rows of an N×3 row-major matrix.
struct PointCloudAdaptor {
  const Points3d& points;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points.rows()); }
  double kdtree_get_pt(std::size_t index, std::size_t dim) const {
    return points(static_cast<Eigen::Index>(index), static_cast<Eigen::Index>(dim));
  }
  template <class BoundingBox>
  bool kdtree_get_bbox(BoundingBox& /*bbox*/) const {
    return false;
  }
};

using KdTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointCloudAdaptor>,
                                                   PointCloudAdaptor, 3, std::size_t>;

// Squared distance accumulated coordinate by coordinate, x then y then z: the order nanoflann's
// L2_Simple_Adaptor uses, so the brute-force and k-d tree minima are the same numbers.
double SquaredDistance(const Points3d& a, Eigen::Index i, const Points3d& b, Eigen::Index j) {
  double sum = 0;
  for (int d = 0; d < 3; ++d) {
    const double diff = a(i, d) - b(j, d);
    sum += diff * diff;
  }
  return sum;
}

struct PosedPoints {
  Points3d estimate, truth;
};

PosedPoints Pose(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) {
  PV_CHECK_MSG(model_points.rows() > 0, "pose metrics need at least one model point");
  const Points3d points = model_points.cast<double>();
  return {estimate.Apply(points), truth.Apply(points)};
}

}  // namespace

double AddError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) {
  const PosedPoints posed = Pose(model_points, estimate, truth);
  return (posed.estimate - posed.truth).rowwise().norm().mean();
}

double AddSError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) {
  const PosedPoints posed = Pose(model_points, estimate, truth);
  const PointCloudAdaptor cloud{posed.estimate};
  const KdTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  double sum = 0;
  for (Eigen::Index i = 0; i < posed.truth.rows(); ++i) {
    const Eigen::RowVector3d query = posed.truth.row(i);
    std::size_t nearest = 0;
    double nearest_sq = 0;
    nanoflann::KNNResultSet<double, std::size_t> result(1);
    result.init(&nearest, &nearest_sq);
    tree.findNeighbors(result, query.data(), nanoflann::SearchParams());
    sum += std::sqrt(nearest_sq);
  }
  return sum / static_cast<double>(posed.truth.rows());
}

double AddSErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth) {
  const PosedPoints posed = Pose(model_points, estimate, truth);
  double sum = 0;
  for (Eigen::Index i = 0; i < posed.truth.rows(); ++i) {
    double best_sq = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = 0; j < posed.estimate.rows(); ++j) {
      best_sq = std::min(best_sq, SquaredDistance(posed.truth, i, posed.estimate, j));
    }
    sum += std::sqrt(best_sq);
  }
  return sum / static_cast<double>(posed.truth.rows());
}

double AddOrAddSError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                      bool symmetric) {
  return symmetric ? AddSError(model_points, estimate, truth) : AddError(model_points, estimate, truth);
}

double RotationErrorDeg(const Eigen::Matrix3d& estimate, const Eigen::Matrix3d& truth) {
  const Eigen::Matrix3d m = estimate * truth.transpose();
  const Eigen::Vector3d axis_times_sin(m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1));
  const double angle = std::atan2(0.5 * axis_times_sin.norm(), 0.5 * (m.trace() - 1));
  return angle * 180.0 / std::numbers::pi;
}

double TranslationErrorM(const Eigen::Vector3d& estimate, const Eigen::Vector3d& truth) {
  return (estimate - truth).norm();
}

bool IsCorrectByDiameter(double error_m, double diameter_m, double fraction) { return error_m < fraction * diameter_m; }

double AccuracyBelow(std::span<const double> errors, double threshold) {
  if (errors.empty()) return 0;
  const auto correct = std::count_if(errors.begin(), errors.end(), [&](double e) { return e < threshold; });
  return static_cast<double>(correct) / static_cast<double>(errors.size());
}

double YcbVideoAuc(std::span<const double> distances_m, double max_threshold_m) {
  const std::size_t n = distances_m.size();
  if (n == 0 || !(max_threshold_m > 0)) return 0;
  // cal_auc: distances above the threshold become +∞, then sort; the k-th (1-based) of the
  // sorted list has accuracy k/n.
  std::vector<double> sorted(distances_m.begin(), distances_m.end());
  for (double& d : sorted) {
    if (!(d <= max_threshold_m)) d = std::numeric_limits<double>::infinity();
  }
  std::sort(sorted.begin(), sorted.end());
  // VOCap: keep the finite entries; recall points r = [0, d_(1..m), max], precisions
  // a = [0, 1/n .. m/n, m/n]; running maximum (already non-decreasing); sum (r_i − r_{i−1})·a_i
  // over the indices where r changes.
  std::vector<double> r = {0.0};
  std::vector<double> a = {0.0};
  for (std::size_t k = 0; k < n && std::isfinite(sorted[k]); ++k) {
    r.push_back(sorted[k]);
    a.push_back(static_cast<double>(k + 1) / static_cast<double>(n));
  }
  if (r.size() == 1) return 0;
  const double last_accuracy = a.back();
  r.push_back(max_threshold_m);
  a.push_back(last_accuracy);
  for (std::size_t i = 1; i < a.size(); ++i) a[i] = std::max(a[i], a[i - 1]);
  double area = 0;
  for (std::size_t i = 1; i < r.size(); ++i) {
    if (r[i] != r[i - 1]) area += (r[i] - r[i - 1]) * a[i];
  }
  return 100.0 * area / max_threshold_m;
}

}  // namespace posevote::eval
