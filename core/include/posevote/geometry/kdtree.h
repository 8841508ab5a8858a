// KdTree: the one exact nearest-neighbour index of posevote, a static kd-tree (nanoflann, the
// library the reference loaders' kNN wrapper uses) over a fixed 3-D point set. It serves the
// point pyramid's batched searches (geometry::KnnIndex, pyramid.h), the refiners' correspondence
// and normal searches (plugins/solvers) and ADD-S (eval/metrics.h).
//
// Exactness: distances are squared Euclidean in Scalar, accumulated as ((dx² + dy²) + dz²) with
// d = q − p, and among equal distances the smaller point index comes first. The search reports a
// bound slightly above its current k-th distance, so nanoflann hands over ties and its
// incremental box distances cannot prune a true neighbour by rounding: results are a function of
// the points and the query alone (not of the tree's layout or leaf size) and equal a brute-force
// loop's. Nearest (k = 1) walks nanoflann's nodes itself, with the same order, bound and
// tie rule, in a branch-free leaf loop over the points kept in leaf order (about 1.6× faster
// than nanoflann's search with a result set on ADD-S's queries, benchmarks/eval_benchmark.cc).
// Build O(N log N); a query O(log N + k) expected.
// Thread-safety: the const queries may run concurrently. Memory: the tree keeps its own copy of
// the points and one in leaf order, one array per axis (2 × 3N scalars). Instantiated for float
// and double.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

namespace posevote::geometry {

template <typename Scalar>
class KdTree {
 public:
  using Points = Eigen::Matrix<Scalar, Eigen::Dynamic, 3, Eigen::RowMajor>;

  // `points`: N × 3 (N may be 0: every query then finds nothing). Leaf sizes 10–32 measured within
  // 5 % of each other for the 16-NN of 12 800 points; nanoflann's default is 10.
  explicit KdTree(Points points, int leaf_size = 16);
  ~KdTree();
  KdTree(KdTree&&) noexcept;
  KdTree& operator=(KdTree&&) noexcept;

  int size() const;
  const Points& points() const;
  // Every row once, leaf by leaf: queries issued in this order near their own rows walk the tree
  // coherently (ADD-S queries each model point's counterpart).
  const std::vector<int>& LeafOrder() const;

  // The row nearest to `query` (3 coordinates) and its squared distance, or -1 for an empty set
  // or a query with a NaN coordinate (squared_distance then untouched).
  // `seed` ≥ 0: a row known to be near (the previous query's answer, the query's own
  // counterpart); the search starts from its distance, which only makes it faster.
  int Nearest(const Scalar* query, Scalar* squared_distance = nullptr, int seed = -1) const;
  int Nearest(const Eigen::Matrix<Scalar, 3, 1>& query, Scalar* squared_distance = nullptr) const {
    return Nearest(query.data(), squared_distance);
  }

  // The min(k, size) rows nearest to `query`, nearest first, into rows[0..) and their squared
  // distances into squared_distances[0..) (each array holds at least k); returns how many.
  int KNearest(const Scalar* query, int k, int* rows, Scalar* squared_distances) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

extern template class KdTree<float>;
extern template class KdTree<double>;

}  // namespace posevote::geometry
