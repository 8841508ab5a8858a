// Object keypoints by farthest point sampling (FPS), as PVN3D/FFB6D/DFTr select them (docs/references.md §3.3).
//
// The reference C++ (FFB6D utils/dataset_tools/fps/src/farthest_point_sampling.cpp) has two
// variants. The default one starts from a random vertex (`srand(time(0))`) and is therefore not
// reproducible. The "init_center" variant, which PVNet-style tools call, is deterministic: it
// seeds every point's distance with its distance to the bounding-box centre, so the first pick is
// the point farthest from that centre, and the centre keeps acting as an already chosen point.
// posevote implements the deterministic init_center variant:
//   d_i ← ‖p_i − c‖²,  c = bounding-box centre of the points;
//   repeat k times: j ← argmax_{i unselected} d_i (the lowest index on a tie);
//                   select j;  d_i ← min(d_i, ‖p_i − p_j‖²).
// The centre itself is not among the returned keypoints; callers append it as the extra field
// (pipeline::ObjectModel::center).
// Frames and units: whatever the input is in (object frame, metres for models).
// Thread-safety: pure functions. Complexity: O(k·N) time, O(N) memory.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::geometry {

// Indices (into `points`, in selection order) of `num_samples` farthest points, started from
// `seed_point` as described above. Errors: kInvalidArgument when num_samples < 0, when it exceeds
// the number of points, or for a non-finite point.
util::Result<std::vector<int>> FarthestPointSampling(const Points3f& points, int num_samples,
                                                     const Eigen::Vector3d& seed_point);

// The same, seeded with the bounding-box centre of `points` (the reference init_center variant).
util::Result<std::vector<int>> FarthestPointSampling(const Points3f& points, int num_samples);

// The selected points themselves (num_samples × 3, in selection order), seeded with the
// bounding-box centre: the keypoint set of a model whose `points` are its mesh vertices
// (PVN3D's farthest.txt is FPS over the mesh vertices).
util::Result<Points3d> SelectKeypoints(const Points3f& points, int num_keypoints = 8);

}  // namespace posevote::geometry
