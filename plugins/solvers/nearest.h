// NearestPointIndex: a static kd-tree (nanoflann, the library the reference's kNN wrapper
// uses) over a fixed point set, for the nearest-neighbour searches of point-to-plane
// refinement. Build O(N log N); a query O(log N) on average. Points are float, in whatever
// frame the caller uses (metres).
// Thread-safety: queries are const and may run concurrently; the index borrows nothing (it
// keeps its own copy of the points).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "posevote/geometry/types.h"

namespace posevote::solvers {

class NearestPointIndex {
 public:
  explicit NearestPointIndex(Points3f points);
  ~NearestPointIndex();
  NearestPointIndex(NearestPointIndex&&) noexcept;
  NearestPointIndex& operator=(NearestPointIndex&&) noexcept;

  // Row of the point nearest to `query` and its squared distance (m²); -1 when the set is
  // empty. `query` must be finite.
  int Nearest(const Eigen::Vector3f& query, float* squared_distance) const;

  // The min(k, size) rows nearest to `query`, nearest first, into `rows` and their squared
  // distances (m²) into `squared_distances` (both resized); returns how many were found.
  int KNearest(const Eigen::Vector3f& query, int k, std::vector<int>& rows,
               std::vector<float>& squared_distances) const;

  const Points3f& points() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace posevote::solvers
