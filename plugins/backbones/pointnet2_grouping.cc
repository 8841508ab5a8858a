#include "backbones/pointnet2_grouping.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>

#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/pyramid.h"
#include "posevote/util/check.h"

namespace posevote::backbones {

std::vector<int> PointNet2Fps(const Points3f& points, int num_samples) {
  PV_CHECK(num_samples >= 1 && num_samples <= points.rows());
  // Row 0 first; seeding every distance with the distance to row 0 makes row 0 act as picked.
  auto rest = geometry::FarthestPointSampling(points, num_samples - 1, points.row(0).cast<double>().transpose());
  PV_CHECK_MSG(rest.ok(), rest.status().message());
  std::vector<int> order;
  order.reserve(static_cast<std::size_t>(num_samples));
  order.push_back(0);
  order.insert(order.end(), rest->begin(), rest->end());
  return order;
}

namespace {

struct CellKey {
  std::int64_t x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellHash {
  std::size_t operator()(const CellKey& k) const {
    return static_cast<std::size_t>(k.x * 73856093) ^ static_cast<std::size_t>(k.y * 19349663) ^
           static_cast<std::size_t>(k.z * 83492791);
  }
};

CellKey CellOf(float x, float y, float z, float cell) {
  return {static_cast<std::int64_t>(std::floor(x / cell)), static_cast<std::int64_t>(std::floor(y / cell)),
          static_cast<std::int64_t>(std::floor(z / cell))};
}

}  // namespace

Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> BallQuery(const Points3f& points,
                                                                              const Points3f& centres, float radius,
                                                                              int nsample) {
  PV_CHECK(radius > 0.0f && nsample >= 1);
  const float radius2 = radius * radius;
  // Rows of each cell, in increasing row order (inserted in row order).
  std::unordered_map<CellKey, std::vector<int>, CellHash> grid;
  grid.reserve(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    grid[CellOf(points(i, 0), points(i, 1), points(i, 2), radius)].push_back(static_cast<int>(i));
  }
  Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> out(centres.rows(), nsample);
  std::vector<int> found;
  for (Eigen::Index c = 0; c < centres.rows(); ++c) {
    const float cx = centres(c, 0), cy = centres(c, 1), cz = centres(c, 2);
    const CellKey home = CellOf(cx, cy, cz, radius);
    found.clear();
    for (std::int64_t dx = -1; dx <= 1; ++dx) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find({home.x + dx, home.y + dy, home.z + dz});
          if (it == grid.end()) continue;
          for (const int i : it->second) {
            // The same float expression as the CUDA kernel.
            const float ex = points(i, 0) - cx, ey = points(i, 1) - cy, ez = points(i, 2) - cz;
            if (ex * ex + ey * ey + ez * ez < radius2) found.push_back(i);
          }
        }
      }
    }
    // The first nsample in row order.
    const std::size_t keep = std::min<std::size_t>(found.size(), static_cast<std::size_t>(nsample));
    std::partial_sort(found.begin(), found.begin() + static_cast<std::ptrdiff_t>(keep), found.end());
    const int fill = keep == 0 ? 0 : found[0];
    for (int s = 0; s < nsample; ++s) out(c, s) = static_cast<std::size_t>(s) < keep ? found[static_cast<std::size_t>(s)] : fill;
  }
  return out;
}

ThreeNearestResult ThreeNearest(const Points3f& known, const Points3f& queries) {
  PV_CHECK(known.rows() >= 3);
  const geometry::KnnIndex index(known);
  const Eigen::MatrixXi nearest = index.Search(queries, 3);
  ThreeNearestResult out;
  out.index.resize(queries.rows(), 3);
  out.weight.resize(queries.rows(), 3);
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    float sum = 0.0f;
    for (int j = 0; j < 3; ++j) {
      const int i = nearest(q, j);
      const float d = (known.row(i) - queries.row(q)).norm();
      out.index(q, j) = i;
      out.weight(q, j) = 1.0f / (d + 1e-8f);
      sum += out.weight(q, j);
    }
    out.weight.row(q) /= sum;
  }
  return out;
}

}  // namespace posevote::backbones
