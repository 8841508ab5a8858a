// voter/ransac: the 3-D analogue of PVNet's RANSAC voting [PVNet] (docs/references.md §2.5), with
// hypotheses from pairs of vote lines and a confidence-weighted least-squares refit.
//
// Per field, on the usable votes (point p_i, unit direction v_i = o_i/‖o_i‖):
//   1. Each round draws `hypotheses` pairs of distinct votes (uniformly, std::mt19937 seeded
//      with {seed, field index}, so every field is reproducible on its own). A pair's hypothesis
//      is the midpoint of the common perpendicular of its two lines; near-parallel pairs
//      (sin² of their angle < kRansacParallelSin2) give none but still count as drawn.
//   2. Vote i supports hypothesis h when cos∠(p_i − h, v_i) > inlier_cos. Since offset = point −
//      keypoint, p_i − h points along +v_i at the true keypoint ([PVNet] compares h − x_i with
//      its direction field, which points the other way).
//   3. The hypothesis with the most inliers wins (ties: the earliest drawn). After each round,
//      stop when 1 − (1 − r²)^H > confidence, with r the winner's inlier ratio and H the
//      hypotheses drawn so far, or after max_rounds rounds.
//   4. Refit: the WVWV solve (line_solver.h) with confidence weights, restricted to the
//      winner's inliers — the same code voter/wvwv runs, not a copy.
//
// Reported per field: the refit position, covariance, condition and spread (as voter/wvwv) and
// inlier_counts = the winner's inliers. Fewer than 2 usable votes or no hypothesis at all (all
// pairs parallel) fall back to the solve over every usable vote with a kDegenerate field_status.
//
// Thread-safety: Vote() is const; each call and each field has its own generator. Complexity
// per field: O(rounds · hypotheses · n) time, O(n) scratch allocated once per call.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::voting {

// Pairs of lines closer to parallel than this (sin² of the angle, i.e. < 0.057°) give no hypothesis.
inline constexpr double kRansacParallelSin2 = 1e-6;

struct RansacOptions {
  int hypotheses = 128;      // hypotheses per round ([PVNet] 128)
  double inlier_cos = 0.99;  // inlier when cos∠(p_i − h, v_i) > inlier_cos ([PVNet] 0.99)
  double confidence = 0.99;  // stop when 1 − (1 − r²)^H exceeds it ([PVNet] 0.99)
  int max_rounds = 20;       // rounds at most ([PVNet] 20)
  int seed = 0;              // std::mt19937 seed (with the field index)
};

config::OptionsSchema<RansacOptions> RansacSchema();

class RansacVoter final : public pipeline::Voter {
 public:
  // kInvalidArgument with RansacSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<RansacVoter>> Create(const RansacOptions& options);
  util::Result<pipeline::Keypoints> Vote(const pipeline::VoteInput& input) const override;
  std::vector<std::string> Requires() const override;  // offsets (directions suffice)
  std::vector<std::string> Provides() const override;  // keypoints, keypoint_covariance
  const RansacOptions& options() const { return options_; }

 private:
  explicit RansacVoter(const RansacOptions& options);
  RansacOptions options_;
};

}  // namespace posevote::voting
