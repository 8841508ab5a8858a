// Synthetic votes with known truth, for the voting tests and benchmarks (and voter swap
// experiments): one object whose points and keypoints are uniform in camera-frame boxes, with
// exact offsets o = p − kp that are then degraded.
//
// Degradations, applied per vote in this order (std::mt19937 with `seed`, so reproducible):
//   angular noise: rotate o by an angle ~ N(0, σ) degrees about a random axis ⊥ o (the length
//                  is kept);
//   magnitude noise: ‖o‖ ← ‖o‖·max(0, 1 + N(0, σ_rel));
//   outliers: with probability outlier_fraction, a uniformly random direction (same length).
// Units: metres, degrees where named. Thread-safety: pure function.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "posevote/pipeline/types.h"

namespace posevote::voting {

struct SyntheticVoteOptions {
  int num_points = 2000;                                        // M
  int num_fields = 9;                                           // F keypoints (e.g. 8 + the center)
  Eigen::Vector3d box_center = Eigen::Vector3d(0.0, 0.0, 0.8);  // camera frame (m)
  double box_size_m = 0.2;                                      // side of the cube holding the points
  double keypoint_box_size_m = 0.2;                             // side of the (concentric) cube holding the keypoints
  double angular_noise_deg = 0.0;                               // σ of the direction error
  double magnitude_noise = 0.0;                                 // relative σ of the length error
  double outlier_fraction = 0.0;                                // share of votes with a random direction
  // Confidences: none (weights empty), or per vote c ~ U(0.5, 1) for inliers and U(0, 0.5) for
  // outliers, so that confidence ranks inliers first like a trained head would.
  bool with_confidences = false;
  std::uint32_t seed = 0;
};

struct SyntheticVotes {
  pipeline::VoteInput input;               // obj_id 1
  Points3d keypoints;                      // F × 3 true positions (camera frame, m)
  std::vector<std::vector<bool>> outlier;  // F × M: which votes were replaced
};

SyntheticVotes MakeSyntheticVotes(const SyntheticVoteOptions& options);

}  // namespace posevote::voting
