// The CPU sampling and grouping of backbone/pointnet2 (PointNet++ [PVN3D], the CUDA ops of
// `pointnet2_utils` as PVN3D uses them), torch-free. Points are rows (metres, camera frame);
// indices are rows of the given point set.
//
//   PointNet2Fps: furthest point sampling as `furthest_point_sample`: the first pick is row 0,
//     then repeatedly the row farthest (squared Euclidean) from everything picked so far, the
//     lowest row on a tie. Implemented with geometry::FarthestPointSampling seeded at row 0.
//   BallQuery: `ball_query(radius, nsample)`: for each centre, the first nsample rows in row order
//     with ‖p − c‖² < radius² (float, strict); when fewer are found, the free slots repeat the
//     first row found, and a centre with none gets all 0. Implemented with a uniform grid of
//     cell size `radius` (27 cells per centre), so the cost is proportional to the points near
//     each centre rather than to the whole set.
//   ThreeNearest: `three_nn` + the inverse-distance weights of PointnetFPModule: the 3 nearest
//     known rows of each query (geometry::KnnIndex, exact, ties to the lower row) and weights
//     w_i = (1 / (d_i + 1e-8)) / Σ_j 1 / (d_j + 1e-8), d = Euclidean distance.
// Thread-safety: pure functions. Errors: PV_CHECK on sizes (the backbone checks them at Bind).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "posevote/geometry/types.h"

namespace posevote::backbones {

// `num_samples` rows of `points` (1 ≤ num_samples ≤ rows), in selection order, starting with 0.
std::vector<int> PointNet2Fps(const Points3f& points, int num_samples);

// centres.rows() × nsample row indices into `points` (see above). radius > 0, nsample ≥ 1.
Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> BallQuery(const Points3f& points,
                                                                              const Points3f& centres, float radius,
                                                                              int nsample);

struct ThreeNearestResult {
  Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> index;     // queries × 3, nearest first
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> weight;  // queries × 3, rows sum to 1
};
// `known` needs at least 3 rows.
ThreeNearestResult ThreeNearest(const Points3f& known, const Points3f& queries);

}  // namespace posevote::backbones
