#include "posevote/pipeline/instances.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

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

  // 1.–2. Seeds climb the kernel density (10⁻³·h and 300 iterations: [PVN3D]'s MeanShiftTorch).
  const double inv_two_h2 = 0.5 / (bandwidth_m * bandwidth_m);
  const double stop = 1e-3 * bandwidth_m;
  const std::size_t stride =
      (finite.size() + static_cast<std::size_t>(max_seeds) - 1) / static_cast<std::size_t>(max_seeds);
  std::vector<Eigen::Vector3d> seeds;
  for (std::size_t s = 0; s < finite.size(); s += stride) {
    Eigen::Vector3d x = centers.row(finite[s]).transpose();
    for (int iteration = 0; iteration < 300; ++iteration) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double weight = 0;
      for (const int j : finite) {
        const Eigen::Vector3d q = centers.row(j).transpose();
        const double w = std::exp(-(q - x).squaredNorm() * inv_two_h2);
        sum += w * q;
        weight += w;
      }
      if (!(weight > 0)) break;  // every weight underflowed: x stays where it is
      const Eigen::Vector3d next = sum / weight;
      const double moved = (next - x).norm();
      x = next;
      if (moved < stop) break;
    }
    seeds.push_back(x);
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
