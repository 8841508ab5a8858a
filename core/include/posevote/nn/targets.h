// Training targets and augmentation (torch-free; the trainer turns them into tensors).
//
// Targets per sampled point, from the ground-truth poses of the frame (docs/references.md §2.4, §3.5):
//   label    = the object id of the point's pixel in the visible-mask label map
//              (Observation::gt_labels; 0 = background);
//   offset_f = p − (R·kp_f + t) for keypoint f of that object's model (f < K), and
//              p − (R·center + t) for the center (f = K), metres, camera frame; 0 on background
//              points (the loss only reads foreground points).
// With several instances of one object in a frame, a point takes the pose of its own instance
// from the instance mask (Observation::gt_instances, built from the visible masks); a point
// without one (a frame with no instance map, or an instance of another object where two masks
// overlap) takes the instance whose posed center is nearest to it.
//
// Augmentation (the reference's synthetic-frame augmentation, docs/references.md §3.10, reduced to what a
// frame with masks allows): colour jitter (brightness, contrast, saturation, hue), a random
// background (the colours of label-0 pixels replaced by smooth random colour noise), and
// Gaussian depth noise on valid pixels. All of it is drawn from a seeded std::mt19937_64, so a
// given (frame, seed) always gives the same result.
//
// Thread-safety: pure functions.
#pragma once

#include <cstdint>
#include <vector>

#include "posevote/pipeline/config.h"
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::nn {

struct PointTargets {
  int num_keypoints = 0;          // K (the center is field K)
  std::vector<int> labels;        // N object ids (0 = background)
  std::vector<Points3f> offsets;  // K + 1 of N × 3, point − keypoint (m)
  int num_foreground() const;
};

// Targets for `observation` (preprocessed from `frame`). Every model of a labelled object must
// have exactly `num_keypoints` keypoints. Errors (kInvalidArgument / kFailedPrecondition): the
// observation has no gt_labels (the frame had no label map), a label without a ground-truth pose
// in the frame, an object missing from `objects`, or a keypoint count mismatch (naming the object).
//
// With `canonical_symmetries`, the pose of an object with symmetries (ObjectModel::symmetries) is
// first replaced by the equivalent pose pose∘S whose rotation is nearest the camera's axes (the
// largest trace of R·R_S; the first on a tie, the identity first): the symmetric poses look the
// same, so the targets become a function of what the network sees, where the raw pose makes
// them ambiguous (the L1 optimum of ambiguous keypoints is their median, near the axis).
util::Result<PointTargets> ComputePointTargets(const pipeline::Frame& frame, const pipeline::Observation& observation,
                                               const pipeline::ObjectSet& objects, int num_keypoints,
                                               bool canonical_symmetries = false);

// The pose among pose∘S (S in `symmetries`) whose rotation has the largest trace (the first on a
// tie); `pose` itself when `symmetries` is empty.
geometry::Rigid3d CanonicalSymmetricPose(const geometry::Rigid3d& pose, const std::vector<geometry::Rigid3d>& symmetries);

// Augments `frame` in place (rgb and depth; label map and poses unchanged) as described above.
void AugmentFrame(pipeline::Frame& frame, const pipeline::AugmentOptions& options, std::uint64_t seed);

}  // namespace posevote::nn
