#include "posevote/geometry/kdtree.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <nanoflann.hpp>
#include <utility>
#include <vector>

#include "posevote/util/check.h"

namespace posevote::geometry {
namespace {

// nanoflann's dataset interface over one coordinate array per axis.
template <typename Scalar>
struct PointsAdaptor {
  const std::array<std::vector<Scalar>, 3>* coords;
  std::size_t kdtree_get_point_count() const { return (*coords)[0].size(); }
  Scalar kdtree_get_pt(std::uint32_t index, std::size_t dim) const { return (*coords)[dim][index]; }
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

  OrderedKnnResult(int k, int* indices, Scalar* distances, const int* rows)
      : k_(k), indices_(indices), distances_(distances), rows_(rows) {}

  std::size_t size() const { return static_cast<std::size_t>(count_); }
  bool full() const { return count_ == k_; }
  Scalar worstDist() const { return bound_; }

  bool addPoint(Scalar distance, std::uint32_t position) {
    const int index = rows_[position];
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
  const int* rows_;
  Scalar bound_ = std::numeric_limits<Scalar>::max();
};

// The nearest point to q below the bound of (best, best_row) in `node`, by (distance, row):
// nanoflann's own traversal (nearer child first, the farther one only when the incremental
// distance to its cell, gap_sq with the per-axis parts `gaps`, is within SearchBound(best)),
// written out for k = 1 with a branch-free leaf loop over the coordinate arrays `coords` of the
// points in leaf order (rows: their rows). About 1.6× as fast as findNeighbors with a result set for
// the ADD-S queries (benchmarks/eval_benchmark.cc). A free function in this file, not a member:
// internal linkage lets the compiler call (and inline) the recursion directly in the shared
// library rather than through the PLT.
template <typename Scalar, typename Node>
void NearestInCell(const Node* node, const Scalar* q, Scalar gap_sq, Scalar* gaps, const std::vector<Scalar>* coords,
                   const int* rows, Scalar& best, int& best_row) {
  if (node->child1 == nullptr && node->child2 == nullptr) {
    const auto begin = static_cast<std::size_t>(node->node_type.lr.left);
    const auto end = static_cast<std::size_t>(node->node_type.lr.right);
    for (std::size_t k = begin; k < end; ++k) {
      const Scalar dx = q[0] - coords[0][k], dy = q[1] - coords[1][k], dz = q[2] - coords[2][k];
      const Scalar distance = (dx * dx + dy * dy) + dz * dz;  // as Metric::evalMetric: x, y, then z
      // Before(distance, row, best, best_row) without short-circuit branches, which mispredict
      // here (they cost a third of the search).
      const int row = rows[k];
      const bool before = (distance < best) | ((distance == best) & (row < best_row));
      best = before ? distance : best;
      best_row = before ? row : best_row;
    }
    return;
  }
  const int axis = node->node_type.sub.divfeat;
  const Scalar to_low = q[axis] - node->node_type.sub.divlow, to_high = q[axis] - node->node_type.sub.divhigh;
  const bool low_first = to_low + to_high < 0;
  const Scalar cut = low_first ? to_high : to_low;  // to the farther child's cell
  NearestInCell(low_first ? node->child1 : node->child2, q, gap_sq, gaps, coords, rows, best, best_row);
  const Scalar saved = gaps[axis];
  const Scalar far_gap_sq = gap_sq + cut * cut - saved;
  if (far_gap_sq <= SearchBound(best)) {
    gaps[axis] = cut * cut;
    NearestInCell(low_first ? node->child2 : node->child1, q, far_gap_sq, gaps, coords, rows, best, best_row);
    gaps[axis] = saved;
  }
}

}  // namespace

template <typename Scalar>
struct KdTree<Scalar>::Impl {
  // nanoflann builds over the coordinate arrays in row order; then they are permuted into its
  // leaf order and the tree reads them through the identity permutation, so a leaf's points are
  // contiguous and the search has no index indirection. rows maps a leaf-order position back to
  // its row.
  Impl(Points p, int leaf_size)
      : points(std::move(p)),
        coords(Columns(points)),
        adaptor{&coords},
        tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size))) {
    const std::size_t n = tree.vAcc.size();
    rows.resize(n);
    for (std::size_t k = 0; k < n; ++k) rows[k] = static_cast<int>(tree.vAcc[k]);
    for (int d = 0; d < 3; ++d) {
      std::vector<Scalar> ordered(n);
      for (std::size_t k = 0; k < n; ++k) ordered[k] = coords[d][static_cast<std::size_t>(rows[k])];
      coords[d].swap(ordered);
    }
    for (std::size_t k = 0; k < n; ++k) tree.vAcc[k] = static_cast<std::uint32_t>(k);
  }

  static std::array<std::vector<Scalar>, 3> Columns(const Points& points) {
    std::array<std::vector<Scalar>, 3> columns;
    for (int d = 0; d < 3; ++d) {
      columns[d].resize(static_cast<std::size_t>(points.rows()));
      for (Eigen::Index i = 0; i < points.rows(); ++i) columns[d][static_cast<std::size_t>(i)] = points(i, d);
    }
    return columns;
  }

  Points points;
  std::array<std::vector<Scalar>, 3> coords;  // one array per axis; in leaf order once built
  std::vector<int> rows;                      // row of each leaf-order position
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
  Scalar best = std::numeric_limits<Scalar>::infinity();
  int best_row = std::numeric_limits<int>::max();  // none yet: any row comes before it
  if (seed >= 0) {
    best = SquaredDistance<Scalar>(query, impl_->points, static_cast<std::uint32_t>(seed));
    best_row = seed;
  }
  // The root's cell is the whole space here (a lower bound of 0), where nanoflann starts from
  // the points' bounding box: a query outside it visits the same leaves, a little later.
  Scalar gaps[3] = {0, 0, 0};
  NearestInCell(impl_->tree.root_node, query, Scalar(0), gaps, impl_->coords.data(), impl_->rows.data(), best,
                best_row);
  if (best_row == std::numeric_limits<int>::max()) return -1;  // a NaN coordinate: nothing is nearer
  if (squared_distance != nullptr) *squared_distance = best;
  return best_row;
}

template <typename Scalar>
int KdTree<Scalar>::KNearest(const Scalar* query, int k, int* rows, Scalar* squared_distances) const {
  const int wanted = std::max(0, std::min(k, size()));
  if (wanted == 0) return 0;
  OrderedKnnResult<Scalar> result(wanted, rows, squared_distances, impl_->rows.data());
  impl_->tree.findNeighbors(result, query, nanoflann::SearchParams());
  return static_cast<int>(result.size());
}

template <typename Scalar>
const std::vector<int>& KdTree<Scalar>::LeafOrder() const {
  return impl_->rows;
}

template class KdTree<float>;
template class KdTree<double>;

}  // namespace posevote::geometry
