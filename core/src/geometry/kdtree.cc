#include "posevote/geometry/kdtree.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <nanoflann.hpp>
#include <utility>

#include "posevote/util/check.h"

namespace posevote::geometry {
namespace {

// nanoflann's dataset interface over a row-major N × 3 matrix.
template <typename Scalar>
struct PointsAdaptor {
  const typename KdTree<Scalar>::Points* points;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points->rows()); }
  Scalar kdtree_get_pt(std::uint32_t index, std::size_t dim) const {
    return (*points)(static_cast<Eigen::Index>(index), static_cast<Eigen::Index>(dim));
  }
  template <class BoundingBox>
  bool kdtree_get_bbox(BoundingBox& /*bbox*/) const {
    return false;
  }
};

template <typename Scalar>
using Metric = nanoflann::L2_Simple_Adaptor<Scalar, PointsAdaptor<Scalar>, Scalar, std::uint32_t>;
template <typename Scalar>
using Tree = nanoflann::KDTreeSingleIndexAdaptor<Metric<Scalar>, PointsAdaptor<Scalar>, 3, std::uint32_t>;

// The distance exactly as Metric::evalMetric computes it (the same operations in the same order).
template <typename Scalar>
Scalar SquaredDistance(const Scalar* q, const typename KdTree<Scalar>::Points& points, std::uint32_t index) {
  Scalar result = 0;
  for (int d = 0; d < 3; ++d) {
    const Scalar diff = q[d] - points(static_cast<Eigen::Index>(index), d);
    result += diff * diff;
  }
  return result;
}

// Lexicographic (distance, index) order.
template <typename Scalar, typename Index>
bool Before(Scalar d1, Index i1, Scalar d2, Index i2) {
  return d1 < d2 || (d1 == d2 && i1 < i2);
}

// The search bound reported for a k-th distance `worst` (see OrderedKnnResult).
template <typename Scalar>
Scalar SearchBound(Scalar worst) {
  return worst + worst * Scalar(0x1p-12) + std::numeric_limits<Scalar>::min();
}

// The k smallest (distance, index) pairs in lexicographic order. nanoflann admits a point only
// if its distance is below worstDist() and prunes a branch only if its lower bound exceeds
// worstDist(); reporting a bound slightly above the current k-th distance makes it hand over
// ties too (which addPoint then orders by index) and absorbs the rounding of its incremental box
// distances, so the result is exact. The slack only costs a few extra distance evaluations.
template <typename Scalar>
class OrderedKnnResult {
 public:
  using DistanceType = Scalar;
  using IndexType = std::uint32_t;

  OrderedKnnResult(int k, int* indices, Scalar* distances) : k_(k), indices_(indices), distances_(distances) {}

  std::size_t size() const { return static_cast<std::size_t>(count_); }
  bool full() const { return count_ == k_; }
  Scalar worstDist() const { return bound_; }

  bool addPoint(Scalar distance, std::uint32_t point) {
    const auto index = static_cast<int>(point);  // < size() ≤ INT_MAX
    if (count_ == k_ && !Before(distance, index, distances_[k_ - 1], indices_[k_ - 1])) return true;
    int i = count_ == k_ ? k_ - 1 : count_++;
    for (; i > 0 && Before(distance, index, distances_[i - 1], indices_[i - 1]); --i) {
      distances_[i] = distances_[i - 1];
      indices_[i] = indices_[i - 1];
    }
    distances_[i] = distance;
    indices_[i] = index;
    if (count_ == k_) bound_ = SearchBound(distances_[k_ - 1]);
    return true;
  }

 private:
  int k_;
  int count_ = 0;
  int* indices_;
  Scalar* distances_;
  Scalar bound_ = std::numeric_limits<Scalar>::max();
};

// OrderedKnnResult for k = 1.
template <typename Scalar>
class OrderedNearestResult {
 public:
  using DistanceType = Scalar;
  using IndexType = std::uint32_t;

  std::size_t size() const { return found_ ? 1 : 0; }
  bool full() const { return found_; }
  Scalar worstDist() const { return bound_; }
  std::uint32_t index() const { return index_; }
  Scalar distance() const { return distance_; }

  bool addPoint(Scalar distance, std::uint32_t index) {
    if (!found_ || Before(distance, index, distance_, index_)) {
      found_ = true;
      distance_ = distance;
      index_ = index;
      bound_ = SearchBound(distance);
    }
    return true;
  }

 private:
  bool found_ = false;
  Scalar distance_ = 0;
  std::uint32_t index_ = 0;
  Scalar bound_ = std::numeric_limits<Scalar>::max();
};

}  // namespace

template <typename Scalar>
struct KdTree<Scalar>::Impl {
  Impl(Points p, int leaf_size)
      : points(std::move(p)),
        adaptor{&points},
        tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size))) {}
  Points points;
  PointsAdaptor<Scalar> adaptor;
  Tree<Scalar> tree;
};

template <typename Scalar>
KdTree<Scalar>::KdTree(Points points, int leaf_size) {
  PV_CHECK_MSG(points.rows() <= std::numeric_limits<int>::max(), "too many points for int indices");
  PV_CHECK_MSG(leaf_size >= 1, "leaf_size must be positive");
  impl_ = std::make_unique<Impl>(std::move(points), leaf_size);
}

template <typename Scalar>
KdTree<Scalar>::~KdTree() = default;
template <typename Scalar>
KdTree<Scalar>::KdTree(KdTree&&) noexcept = default;
template <typename Scalar>
KdTree<Scalar>& KdTree<Scalar>::operator=(KdTree&&) noexcept = default;

template <typename Scalar>
int KdTree<Scalar>::size() const {
  return static_cast<int>(impl_->points.rows());
}

template <typename Scalar>
const typename KdTree<Scalar>::Points& KdTree<Scalar>::points() const {
  return impl_->points;
}

template <typename Scalar>
int KdTree<Scalar>::Nearest(const Scalar* query, Scalar* squared_distance, int seed) const {
  if (impl_->points.rows() == 0) return -1;
  OrderedNearestResult<Scalar> result;
  if (seed >= 0) {
    const auto row = static_cast<std::uint32_t>(seed);
    result.addPoint(SquaredDistance<Scalar>(query, impl_->points, row), row);
  }
  impl_->tree.findNeighbors(result, query, nanoflann::SearchParams());
  if (squared_distance != nullptr) *squared_distance = result.distance();
  return static_cast<int>(result.index());
}

template <typename Scalar>
int KdTree<Scalar>::KNearest(const Scalar* query, int k, int* rows, Scalar* squared_distances) const {
  const int wanted = std::max(0, std::min(k, size()));
  if (wanted == 0) return 0;
  OrderedKnnResult<Scalar> result(wanted, rows, squared_distances);
  impl_->tree.findNeighbors(result, query, nanoflann::SearchParams());
  return static_cast<int>(result.size());
}

template class KdTree<float>;
template class KdTree<double>;

}  // namespace posevote::geometry
