// voter/wvwv: weighted vector-wise voting [DFTr].
//
// Per field (keypoint or center) of one object: the unit directions v_i = o_i/‖o_i‖ of the
// usable votes, optionally only the top_k most confident, and the minimum-norm solution of
// A x = b with A = Σ c_i (I − v_i v_iᵀ), b = Σ c_i (I − v_i v_iᵀ) p_i (line_solver.h). This is
// `vector2Kps.linear_decode_point` of the released DFTr code (docs/references.md §2.2), which keeps the
// top 80 by sigmoid confidence and solves with np.linalg.lstsq.
//
// Reported per field: the position (camera frame, m); condition = λ_max(A)/λ_min(A) (inf when
// singular); spread_m = the weighted RMS point-to-line distance sqrt(E(x*)/Σc); covariance =
// σ̂²A⁺ with σ̂² = E(x*)/(2n − 3) (m², see LineSolution); inlier_counts = votes used (with
// `robust`: votes within scale_m of the keypoint). field_status is kDegenerate for parallel
// lines or a single vote (the minimum-norm position is still reported) and for a field without
// usable votes (position 0).
//
// Top-k ties go to the lower point index, so a selection is deterministic; without confidences
// (VoteInput::weights empty) every weight is 1 and top_k keeps the first usable votes.
//
// robust: {loss: huber|cauchy, scale_m, iterations} turns on iteratively reweighted least squares
// on the point-to-line distances, started from the plain solution; each iteration is one more
// pass over the same (top-k) votes, so the cost stays linear.
//
// Thread-safety: Vote() is const and keeps its scratch on the stack. Complexity per object:
// O(F·M) time. top_k = 0: one point-major pass over all fields' votes (SweepLines), plus one per
// IRLS iteration. top_k > 0: per field one O(M) selection pass over the confidences (a sampled
// lower bound, then nth_element on the votes above it) and O(k) solve passes. The selection
// buffer is allocated once per call, nothing per field.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"
#include "voting/line_solver.h"

namespace posevote::voting {

struct WvwvRobustOptions {
  RobustLoss loss = RobustLoss::kNone;  // none | huber | cauchy
  double scale_m = 0.01;      // s of the loss (m): residuals above it are down-weighted
  int iterations = 10;        // IRLS reweightings at most
};

struct WvwvOptions {
  int top_k = 80;  // most confident votes per field; 0 = all (80 as in [DFTr]'s code)
  WvwvRobustOptions robust;
};

config::OptionsSchema<WvwvOptions> WvwvSchema();

class WvwvVoter final : public pipeline::Voter {
 public:
  // kInvalidArgument with WvwvSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<WvwvVoter>> Create(const WvwvOptions& options);
  util::Result<pipeline::Keypoints> Vote(const pipeline::VoteInput& input) const override;
  std::vector<std::string> Requires() const override;  // offsets (directions suffice)
  std::vector<std::string> Provides() const override;  // keypoints, keypoint_covariance
  const WvwvOptions& options() const { return options_; }

 private:
  explicit WvwvVoter(const WvwvOptions& options);
  WvwvOptions options_;
  RobustSettings robust_;
};

}  // namespace posevote::voting
