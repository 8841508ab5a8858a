// The center-cluster mask filter of [FFB6D] and [DFTr] (docs/references.md §2.3, §3.2): a switchable step
// between the predictor and the per-object voters that repairs the segmentation with the
// predicted object centers. It changes the masks, and so the metrics, which is why it is its own
// step (pipeline config `mask_filter: {enabled, radius_factor}`) and not part of a voter.
//
// What the reference code does (FFB6D `cal_frame_poses`; DFTr `pvn3d_eval_utils_kpls_v1.py`,
// the same lines), and what this follows:
//   1. For every class c among the labels (label > 0), vote its center from the center field
//      (offsets[K], point − center) of the points labelled c: FFB6D with MeanShift (h = 0.04 m),
//      DFTr with WVWV over all the class's points. Here: `center_voter`, any pipeline::Voter
//      (e.g. voter/wvwv with top_k: 0 for DFTr, voter/meanshift for FFB6D).
//   2. Each point's own predicted center is q_i = p_i − o_ctr,i.
//   3. Each foreground point (label > 0) is given the class c* whose voted center is nearest to
//      q_i, but only when ‖q_i − center(c*)‖ < radius_factor · radius(c*). Otherwise the point
//      KEEPS ITS LABEL: the reference starts from a copy of the mask and overwrites only the
//      points that pass, so the filter never turns a point into background. Background points
//      are never changed. Ties in the nearest center go to the lower class id (torch.min takes
//      the first of the sorted class ids).
// Where this differs: a class whose center vote fails (or comes back with a non-OK field
// status) is no candidate, and is reported in `skipped`; the reference has no failing voter. A
// point whose q_i is not finite keeps its label.
//
// Frames and units: camera frame, metres. Thread-safety: a pure function when `center_voter`
// is (every pipeline::Voter is). Complexity: one center vote per class plus O(N·C) distances for
// N points and C classes.
#pragma once

#include <Eigen/Core>
#include <map>
#include <span>
#include <utility>
#include <vector>

#include "posevote/pipeline/interfaces.h"
#include "posevote/pipeline/pipeline.h"  // ObjectVotes
#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

struct MaskFilterResult {
  std::vector<int> labels;                 // N labels after the filter
  std::map<int, Eigen::Vector3d> centers;  // voted center of each candidate class (camera frame, m)
  std::vector<std::pair<int, Eigen::Vector3d>> candidates;  // every (class, center) points were relabelled by
  std::map<int, util::Status> skipped;     // classes whose center could not be voted, and why
  int num_relabelled = 0;                  // points whose label changed
};

// Relabels `prediction.labels` by the voted class centers (see the file comment).
// `points` are the N observed points (camera frame, m) the prediction is for; `radius_m` the
// radius of each object (ObjectModel::radius, m); radius_factor is 0.8 in the references.
// A labelled class absent from `radius_m` (no object model: a network that knows more objects
// than the scene's model set) is relabelled background and listed in `skipped` (kNotFound).
// Errors: kInvalidArgument for mismatched sizes, a prediction without a center field, a
// radius_factor ≤ 0, or a class in `radius_m` without a positive finite radius;
// kFailedPrecondition when the offsets carry no magnitude (q_i needs it).
util::Result<MaskFilterResult> FilterMaskByCenters(const FieldPrediction& prediction, const Points3f& points,
                                                   const std::map<int, double>& radius_m, double radius_factor,
                                                   const Voter& center_voter);

// The same with several instances per object (the pipeline's `instances.max` > 1): the
// candidates are the instances' own centers (ObjectVotes::center, the MeanShift modes of
// SplitByInstance on this prediction), several per class, so that each point goes to its
// nearest instance; no center is voted and `centers` stays empty. A labelled class with a radius
// but no finite instance center is no candidate and is listed in `skipped` (kNotFound).
util::Result<MaskFilterResult> FilterMaskByCenters(const FieldPrediction& prediction, const Points3f& points,
                                                   const std::map<int, double>& radius_m, double radius_factor,
                                                   std::span<const ObjectVotes> instances);

}  // namespace posevote::pipeline
