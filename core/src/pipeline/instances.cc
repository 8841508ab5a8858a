#include "posevote/pipeline/instances.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "posevote/geometry/meanshift.h"
#include "posevote/util/check.h"

namespace posevote::pipeline {

CenterClusters ClusterCenters(const Points3d& centers, double bandwidth_m, int max_seeds) {
  PV_CHECK_MSG(bandwidth_m > 0 && std::isfinite(bandwidth_m), "ClusterCenters needs a positive bandwidth");
  PV_CHECK_MSG(max_seeds > 0, "ClusterCenters needs at least one seed");
  CenterClusters out;
  const int m = static_cast<int>(centers.rows());
  out.assignment.assign(static_cast<std::size_t>(m), -1);
  std::vector<int> finite;
  for (int i = 0; i < m; ++i) {
    if (centers.row(i).allFinite()) finite.push_back(i);
  }
  if (finite.empty()) return out;

  // 1.–2. Seeds climb the kernel density (geometry/meanshift.h), each until its own move is below
  // 10⁻³·h, at most 300 updates ([PVN3D]'s MeanShiftTorch), in kernel units about the centroid.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const int j : finite) centroid += centers.row(j).transpose();
  centroid /= static_cast<double>(finite.size());
  const double scale = geometry::kGaussianScale / bandwidth_m;
  const auto num_data = static_cast<int>(finite.size());
  const std::size_t stride =
      (finite.size() + static_cast<std::size_t>(max_seeds) - 1) / static_cast<std::size_t>(max_seeds);
  std::vector<double> data[3], climbed[3];
  for (int d = 0; d < 3; ++d) {
    for (const int j : finite) data[d].push_back((centers(j, d) - centroid[d]) * scale);
    for (std::size_t s = 0; s < finite.size(); s += stride) climbed[d].push_back(data[d][s]);
  }
  const auto num_seeds = static_cast<int>(climbed[0].size());
  geometry::MeanShiftClimbOptions climb;
  climb.stop_each = true;
  const double* const data_rows[3] = {data[0].data(), data[1].data(), data[2].data()};
  double* const seed_rows[3] = {climbed[0].data(), climbed[1].data(), climbed[2].data()};
  geometry::MeanShiftClimber().Climb(data_rows, num_data, seed_rows, num_seeds, climb);
  std::vector<Eigen::Vector3d> seeds;
  for (int s = 0; s < num_seeds; ++s) {
    seeds.push_back(centroid + Eigen::Vector3d(climbed[0][s], climbed[1][s], climbed[2][s]) / scale);
  }

  // 3. Rank by support, merge seeds within h of a better one.
  const double h2 = bandwidth_m * bandwidth_m;
  std::vector<int> support(seeds.size(), 0);
  for (std::size_t s = 0; s < seeds.size(); ++s) {
    for (const int j : finite) support[s] += (centers.row(j).transpose() - seeds[s]).squaredNorm() < h2 ? 1 : 0;
  }
  std::vector<std::size_t> rank(seeds.size());
  std::iota(rank.begin(), rank.end(), 0);
  std::stable_sort(rank.begin(), rank.end(), [&](std::size_t a, std::size_t b) { return support[a] > support[b]; });
  std::vector<Eigen::Vector3d> modes;
  for (const std::size_t s : rank) {
    const bool merged = std::any_of(modes.begin(), modes.end(),
                                    [&](const Eigen::Vector3d& mode) { return (mode - seeds[s]).squaredNorm() < h2; });
    if (!merged) modes.push_back(seeds[s]);
  }

  // 4. Nearest mode; modes by member count.
  std::vector<int> members(modes.size(), 0);
  for (const int j : finite) {
    int nearest = 0;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < modes.size(); ++k) {
      const double d2 = (centers.row(j).transpose() - modes[k]).squaredNorm();
      if (d2 < best) {
        best = d2;
        nearest = static_cast<int>(k);
      }
    }
    out.assignment[static_cast<std::size_t>(j)] = nearest;
    ++members[static_cast<std::size_t>(nearest)];
  }
  std::vector<int> order(modes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return members[a] > members[b]; });
  std::vector<int> new_index(modes.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    new_index[static_cast<std::size_t>(order[k])] = static_cast<int>(k);
    out.modes.push_back(modes[static_cast<std::size_t>(order[k])]);
    out.members.push_back(members[static_cast<std::size_t>(order[k])]);
  }
  for (int& a : out.assignment) {
    if (a >= 0) a = new_index[static_cast<std::size_t>(a)];
  }
  return out;
}

}  // namespace posevote::pipeline
