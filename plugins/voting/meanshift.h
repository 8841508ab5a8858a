// voter/meanshift: Gaussian MeanShift on the point votes p_i − o_i, the voter of [PVN3D] and
// [FFB6D] (docs/references.md §3.1). Needs offsets with their true magnitude.
//
// Per field, on the n usable votes A_j = p_j − o_j (camera frame, m), with h = bandwidth_m and
// w(x, y) = exp(−½‖x − y‖²/h²) (the reference's 1/(h√(2π)) cancels in each weighted mean):
//
//   variant: blurring [FFB6D, fixed MeanShiftTorch]: C ← A; repeat C_i ← Σ_j w(C_i, C_j) C_j /
//     Σ_j w(C_i, C_j) for all i at once (all modes move together). Winner: the first i with the
//     most C_j within h of C_i; inliers = those C_j.
//   variant: classic [PVN3D MeanShiftTorch]: C ← A; repeat C_i ← Σ_j w(C_i, A_j) A_j /
//     Σ_j w(C_i, A_j) (shift against the original votes). Winner: the first i with the most
//     original votes A_j within h of A_i — counted among the *original* votes, then C at that
//     index is returned, exactly as PVN3D does (the issue FFB6D #12 fixed in the other variant);
//     inliers = those A_j.
//
//   Both stop after the first update whose largest move is < 1e-3·h, or after max_iterations
//   updates. (The reference's `it > max_iter` test runs max_iter + 1 updates; max_iterations:
//   301 reproduces it.) Ties of the neighbour count go to the first index, like torch.max.
//
// Bandwidth: one default for both variants, bandwidth_m = 0.04 m (FFB6D, and DFTr's LineMOD
// path). PVN3D evaluated with 0.08 m (0.06 m with ICP); its config sets bandwidth_m: 0.08
// explicitly rather than the default changing with the variant, so that a config always says
// what runs and a `--set voter.params.variant=classic` swap changes one thing only.
//
// Confidences are not used for weighting (the references do not); a vote with weight 0 is
// left out like any unusable vote (vote_input.h).
//
// Reported per field: the mode (position), inlier_counts = the winner's neighbour count (the
// size of the reference's `labels` mask), spread_m = RMS distance from the mode to the inlier
// votes A_j. No covariance and no condition number. field_status is kDegenerate for a single
// usable vote (position = that vote) and for none (position 0).
//
// Exactness: the O(n²) definition above, evaluated in full; there is no kernel cutoff and no
// subsampling, so there is no approximation option to turn on. The climb is
// geometry::MeanShiftClimber (geometry/meanshift.h, the one ClusterCenters uses too): a
// single-precision kernel on coordinates relative to the votes' centroid, with double
// accumulation, which keeps positions within ~1e-8 m of a double evaluation (the tests hold it
// to 1e-6 m); neighbour counts and the mode state are double. Modes whose single-precision
// coordinates are identical are evaluated once and weighted by their number (blurring MeanShift
// collapses every cluster onto one such point within a few iterations, after which an
// iteration costs (clusters + stragglers)² instead of n²). A classic mode whose weights all
// underflow in single precision is redone in double; one with no support at all stays put.
//
// Threads: `threads` threads (0 = all hardware threads). An object with several fields hands
// whole fields to OpenMP threads (passed as an explicit num_threads because a process with
// LibTorch may have set the OpenMP default to 1; dynamic, one barrier per object rather than one
// per iteration, so a thread the OS preempts holds up little); a single field splits its rows
// over them (util::ParallelFor inside the climb, OpenMP for the neighbour counts) once an
// iteration has at least 2^17 kernel pairs. Results do not depend on the thread count.
// Thread-safety: Vote() is const, scratch lives on the stack of the call (one per thread).
// Complexity per field: O(iterations · n²) time at worst (see above for the usual case), O(n)
// memory per thread.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/util/status.h"

namespace posevote::voting {

enum class MeanShiftVariant { kBlurring, kClassic };

struct MeanShiftOptions {
  MeanShiftVariant variant = MeanShiftVariant::kBlurring;  // blurring [FFB6D] | classic [PVN3D]
  double bandwidth_m = 0.04;         // Gaussian kernel bandwidth h (m); PVN3D configs set 0.08
  int max_iterations = 300;          // updates at most
  int threads = 0;                   // OpenMP threads for the O(n²) loops; 0 = all hardware threads
};

config::OptionsSchema<MeanShiftOptions> MeanShiftSchema();

class MeanShiftVoter final : public pipeline::Voter {
 public:
  // kInvalidArgument with MeanShiftSchema()'s message for options it refuses.
  static util::Result<std::unique_ptr<MeanShiftVoter>> Create(const MeanShiftOptions& options);
  util::Result<pipeline::Keypoints> Vote(const pipeline::VoteInput& input) const override;
  std::vector<std::string> Requires() const override;  // offsets, offset_magnitude
  std::vector<std::string> Provides() const override;  // keypoints
  const MeanShiftOptions& options() const { return options_; }

 private:
  explicit MeanShiftVoter(const MeanShiftOptions& options);
  MeanShiftOptions options_;
  bool blurring_ = true;
  int threads_ = 1;
};

}  // namespace posevote::voting
