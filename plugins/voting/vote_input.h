// Input checks and result shaping shared by the voters of this family.
//
// A vote i of field f is usable when its point p_i and offset o_i are finite and its weight
// c_i is finite and > 0 (missing weights count as 1); line voters (wvwv, ransac) also need
// o_i ≠ 0 for a direction. Unusable votes are skipped, never propagated: a NaN offset costs
// one vote, not the keypoint. A field without usable votes gets a kDegenerate field_status
// and a zero position; when no field of an object gets a position the whole Vote() fails with
// kDegenerate. Thread-safety: free functions without state.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::voting {

// Finiteness test that vectorises (std::isfinite does not): x − x is 0 only for finite x.
inline bool IsFiniteValue(double x) { return x - x == 0.0; }

// Whether vote `i` of a field is usable (see the file comment). `weights` may be null (all 1).
// Exact and cheap: seven finite floats never overflow a double sum, so the sum is finite exactly
// when all of them are; a finite float's square cannot overflow either, so "finite offset, not
// all zero" is "0 < ‖o‖² < ∞".
inline bool IsUsableVote(const float* points, const float* offsets, const float* weights, int i, bool need_direction) {
  const float* p = points + 3 * i;
  const float* o = offsets + 3 * i;
  const float c = weights == nullptr ? 1.0f : weights[i];
  const double all = double{p[0]} + p[1] + p[2] + o[0] + o[1] + o[2] + c;
  const bool direction = o[0] != 0.0f || o[1] != 0.0f || o[2] != 0.0f;
  return IsFiniteValue(all) && c > 0.0f && (direction || !need_direction);
}

// Shapes and emptiness, of owned votes or a view alike: kInvalidArgument when there are no
// fields, an offsets[f] is not M × 3, weights are neither empty nor F vectors of M, or a view
// comes with owned votes; kDegenerate when M == 0. `voter` names the plugin in the messages.
util::Status CheckVoteInput(const pipeline::VoteInput& input, std::string_view voter);

// F rows of zero positions, all fields OK, 0 inliers, condition +inf (no system yet);
// covariances and condition sized F
// only when the voter reports them.
pipeline::Keypoints MakeKeypoints(int num_fields, bool with_covariance, bool with_condition);

// The end of every Vote(): the keypoints when at least one field has a position (`voted`),
// else kDegenerate naming each field's problem.
util::Result<pipeline::Keypoints> FinishVote(pipeline::Keypoints keypoints, const std::vector<bool>& voted,
                                             std::string_view voter, int obj_id);

// "field f: " + message, the prefix of every per-field Status.
std::string FieldMessage(int field, std::string_view message);

}  // namespace posevote::voting
