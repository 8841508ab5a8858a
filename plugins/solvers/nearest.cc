#include "solvers/nearest.h"

#include <algorithm>
#include <cstddef>
#include <nanoflann.hpp>
#include <utility>

namespace posevote::solvers {

namespace {
// nanoflann's dataset interface over a row-major N × 3 float matrix.
struct PointsAdaptor {
  const Points3f* points;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points->rows()); }
  float kdtree_get_pt(std::size_t index, std::size_t dim) const {
    return (*points)(static_cast<Eigen::Index>(index), static_cast<Eigen::Index>(dim));
  }
  template <typename Box>
  bool kdtree_get_bbox(Box& /*box*/) const {
    return false;
  }
};
using KdTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointsAdaptor>, PointsAdaptor, 3, int>;
}  // namespace

struct NearestPointIndex::Impl {
  explicit Impl(Points3f p) : points(std::move(p)), adaptor{&points}, tree(3, adaptor) {}
  Points3f points;
  PointsAdaptor adaptor;
  KdTree tree;
};

NearestPointIndex::NearestPointIndex(Points3f points) : impl_(std::make_unique<Impl>(std::move(points))) {}
NearestPointIndex::~NearestPointIndex() = default;
NearestPointIndex::NearestPointIndex(NearestPointIndex&&) noexcept = default;
NearestPointIndex& NearestPointIndex::operator=(NearestPointIndex&&) noexcept = default;

int NearestPointIndex::Nearest(const Eigen::Vector3f& query, float* squared_distance) const {
  if (impl_->points.rows() == 0) return -1;
  int index = -1;
  float distance = 0;
  impl_->tree.knnSearch(query.data(), 1, &index, &distance);
  if (squared_distance != nullptr) *squared_distance = distance;
  return index;
}

int NearestPointIndex::KNearest(const Eigen::Vector3f& query, int k, std::vector<int>& rows,
                                std::vector<float>& squared_distances) const {
  const auto wanted = static_cast<std::size_t>(std::max(0, std::min<int>(k, static_cast<int>(impl_->points.rows()))));
  rows.resize(wanted);
  squared_distances.resize(wanted);
  if (wanted == 0) return 0;
  const std::size_t found = impl_->tree.knnSearch(query.data(), wanted, rows.data(), squared_distances.data());
  rows.resize(found);
  squared_distances.resize(found);
  return static_cast<int>(found);
}

const Points3f& NearestPointIndex::points() const { return impl_->points; }

}  // namespace posevote::solvers
