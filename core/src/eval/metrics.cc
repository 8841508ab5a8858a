#include "posevote/eval/metrics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <list>
#include <mutex>
#include <numbers>
#include <vector>

#include "posevote/geometry/kdtree.h"
#include "posevote/util/check.h"

namespace posevote::eval {
namespace {

// Squared distance accumulated coordinate by coordinate, x then y then z: the order the k-d tree
// uses (geometry/kdtree.h), so the brute-force and k-d tree minima are computed alike.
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

// Leaves of 32 points: the 1-NN of many nearby queries against a small fixed set (fewer, fuller
// leaves for the branch-free leaf loop). The queries' own points are kept in the tree's leaf
// order, so that the query loop reads them in sequence.
struct AddSIndex::Impl {
  geometry::KdTree<double> tree;
  Points3d leaf_ordered;  // tree.points() in tree.LeafOrder()
  explicit Impl(const Points3f& model_points) : tree(model_points.cast<double>(), kLeafSize) {
    leaf_ordered.resize(tree.size(), 3);
    for (int k = 0; k < tree.size(); ++k) leaf_ordered.row(k) = tree.points().row(tree.LeafOrder()[k]);
  }
  static constexpr int kLeafSize = 32;
};

AddSIndex::AddSIndex(const Points3f& model_points) {
  PV_CHECK_MSG(model_points.rows() > 0, "pose metrics need at least one model point");
  impl_ = std::make_unique<Impl>(model_points);
}
AddSIndex::AddSIndex(AddSIndex&&) noexcept = default;
AddSIndex& AddSIndex::operator=(AddSIndex&&) noexcept = default;
AddSIndex::~AddSIndex() = default;

double AddSIndex::Error(const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) const {
  // q_i = R_eᵀ(R_g p_i + t_g − t_e) = M p_i + c: the GT-posed point in the estimate's object
  // frame. Equal rotations make M exactly the identity (so equal poses give exactly 0).
  const Eigen::Matrix3d m = estimate.rotation == truth.rotation
                                ? Eigen::Matrix3d::Identity()
                                : Eigen::Matrix3d(estimate.rotation.transpose() * truth.rotation);
  const Eigen::Vector3d c = estimate.rotation.transpose() * (truth.translation - estimate.translation);
  const geometry::KdTree<double>& tree = impl_->tree;
  const std::vector<int>& rows = tree.LeafOrder();
  double sum = 0;
  // Queries in leaf order, so that consecutive ones take nearly the same path; each starts from
  // the bound ‖q_i − p_i‖ of its own counterpart (a close estimate moves q_i little from p_i).
  for (int k = 0; k < tree.size(); ++k) {
    const Eigen::Vector3d q = m * impl_->leaf_ordered.row(k).transpose() + c;
    double squared_distance = 0;
    tree.Nearest(q.data(), &squared_distance, rows[static_cast<std::size_t>(k)]);
    sum += std::sqrt(squared_distance);
  }
  return sum / static_cast<double>(tree.size());
}

namespace {

// The AddSIndex of the most recently used models, keyed by their points' bytes (a copy is kept
// and compared in full, so a model changed in place is never served a stale tree).
class AddSIndexCache {
 public:
  static constexpr std::size_t kCapacity = 16;

  std::shared_ptr<const AddSIndex> Get(const Points3f& points) {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      for (auto it = entries_.begin(); it != entries_.end(); ++it) {
        if (SameBytes(it->points, points)) {
          entries_.splice(entries_.begin(), entries_, it);  // most recently used first
          return entries_.front().index;
        }
      }
    }
    auto index = std::make_shared<const AddSIndex>(points);  // built outside the lock
    const std::lock_guard<std::mutex> lock(mutex_);
    entries_.push_front({points, index});
    if (entries_.size() > kCapacity) entries_.pop_back();
    return index;
  }

 private:
  struct Entry {
    Points3f points;
    std::shared_ptr<const AddSIndex> index;
  };
  static bool SameBytes(const Points3f& a, const Points3f& b) {
    return a.rows() == b.rows() && std::memcmp(a.data(), b.data(), sizeof(float) * 3 * a.rows()) == 0;
  }

  std::mutex mutex_;
  std::list<Entry> entries_;
};

}  // namespace

double AddSError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth) {
  PV_CHECK_MSG(model_points.rows() > 0, "pose metrics need at least one model point");
  static AddSIndexCache* const cache = new AddSIndexCache();  // never destroyed: usable during exit
  return cache->Get(model_points)->Error(estimate, truth);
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
