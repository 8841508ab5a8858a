// Helpers shared by the voting tests: building voters by key, editing VoteInputs, and errors
// against the synthetic truth (voting/synthetic_votes.h).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "posevote/pipeline/interfaces.h"
#include "posevote/pipeline/types.h"
#include "voting/synthetic_votes.h"

namespace posevote::voting::testing {

// A named voter configuration for parametrised tests.
struct VoterCase {
  std::string name;
  std::function<std::unique_ptr<pipeline::Voter>()> make;
  bool line_voter = true;  // votes with lines (wvwv, ransac), not points (meanshift)
};

// A synthetic object in one call; the other SyntheticVoteOptions keep their defaults.
SyntheticVoteOptions SceneOptions(int num_points, int num_fields, double angular_noise_deg, double outlier_fraction,
                                  std::uint32_t seed, bool with_confidences = false);

// wvwv (defaults, top_k 0, cauchy), meanshift (blurring, classic h = 0.08), ransac.
std::vector<VoterCase> AllVoterCases();

// The rows `keep` of every array of `input`, in that order.
pipeline::VoteInput SelectRows(const pipeline::VoteInput& input, const std::vector<int>& keep);

// Per-field distance between voted and true positions (m).
std::vector<double> FieldErrors(const pipeline::Keypoints& keypoints, const Points3d& truth);
double MeanFieldError(const pipeline::Keypoints& keypoints, const Points3d& truth);

// True when every position, spread, covariance and condition is not NaN.
bool NoNaN(const pipeline::Keypoints& keypoints);

}  // namespace posevote::voting::testing
