// Scoring a set of pose estimates (BOP'19 results) against a BOP dataset's ground truth: the
// YCB-Video figures (ADD-S and ADD(-S) AUC, "All" pooled and per-object "Average", ADD(-S) <
// 0.1·d) and the BOP'19 ones (VSD, MSSD, MSPD recalls, AR). `posevote eval` prints and writes
// this report; a pipeline run over a split (issue #7) produces io::BopResult and calls the same
// function.
//
// What is scored (bop_toolkit's eval_calc_errors.py + eval_calc_scores.py, n_top = −1,
// visib_gt_min = −1):
//   - The targets: test_targets_bop19.json (or the file EvaluationOptions::targets_file names)
//     when it exists under the root, else every GT instance of every image of the split (one
//     target per image and object, inst_count = its number of instances).
//   - Per target (image, object): the inst_count estimates of highest score (a stable sort, so
//     equal scores keep the file's order); the other estimates, and estimates of an image or
//     object that is not a target, are not scored (counted in results_unused).
//   - The valid GT instances of a target: its inst_count most visible instances (visib_fract of
//     scene_gt_info.json; without that file, the first inst_count in scene_gt.json order).
//     Every valid GT instance is one "instance" below and counts once in every figure's n.
//   - Errors of every kept estimate against every GT instance of its object in the image: ADD,
//     ADD-S (k-d tree), MSSD, MSPD (over SymmetryTransformations of models_info.json) and VSD
//     (estimate and GT rendered alone with the image's K, the test depth from depth/), with the
//     eval_calc_errors shortcuts: MSSD and the BOP "ad" error are +∞ unless ‖t_e − t_g‖ < d,
//     VSD is 1 for every τ unless the projected bounding spheres overlap.
//   - BOP recall and AR: MSSD ÷ d, MSPD × 640/width, greedy matching per threshold
//     (eval/bop_score.h). ADD(-S) < 0.1·d is the BOP recall of the "ad" error (ADD-S for
//     symmetric objects, ADD otherwise, ÷ d) at threshold 0.1, so a multi-instance image is
//     matched as BOP matches it; for one instance per object it is the classic accuracy.
//   - YCB-Video AUC: each valid GT instance gets the distance of the estimate that the greedy
//     matching with no threshold assigns to it on that distance (+∞ when none is left, which
//     counts as a miss); no shortcut (PoseCNN's convention). ADD-S AUC uses the ADD-S distance,
//     ADD(-S) AUC the ADD-S distance for symmetric objects and ADD otherwise.
//
// Units: metres in everything returned (the AUC and recalls are in percent and in [0, 1] as
// documented per field). The model points are the vertices of the dataset's models (open the
// dataset with models_dir "models_eval" for BOP's resampled evaluation models).
//
// Threads: images are scored in parallel (EvaluationOptions::num_threads); the result does not
// depend on the thread count.
#pragma once

#include <map>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "posevote/eval/bop_errors.h"
#include "posevote/geometry/types.h"
#include "posevote/eval/bop_score.h"
#include "posevote/io/bop.h"
#include "posevote/io/results.h"
#include "posevote/util/status.h"

namespace posevote::eval {

struct EvaluationOptions {
  // Under the dataset root; when the file is missing every GT instance is a target.
  std::string targets_file = "test_targets_bop19.json";
  // Objects scored with ADD-S in "ADD(-S)" and the BOP "ad" error. Empty: the objects that have
  // symmetries in models_info.json. (YCB-Video papers use ids 13, 16, 19, 20, 21; BOP's ycbv
  // list is 1, 13, 14, 16, 18, 19, 20, 21.)
  std::vector<int> symmetric_obj_ids;
  bool vsd = true;  // VSD needs the depth images and two renderings per pair; false skips it (AR then 0)
  VsdOptions vsd_options;
  double max_sym_disc_step = 0.01;  // continuous-symmetry discretisation (SymmetryTransformations)
  double auc_max_threshold_m = 0.1;
  int num_threads = 0;  // 0: std::thread::hardware_concurrency()
  // When not empty, only the targets of these images (scene_id, im_id) are scored (a run over
  // part of a split); estimates for other images count as not scored.
  std::vector<std::pair<int, int>> images;
  // Optional, for a pipeline's results: the voted fields of each result (aligned with `results`,
  // camera frame, metres; an empty matrix: none) and each object's field points (object frame:
  // its K keypoints, then the center when the fields include it). They give the keypoint error.
  std::span<const Points3d> result_keypoints;
  std::map<int, Points3d> model_fields;
  double proj_threshold_px = 5.0;  // the "2D Projection" accuracy threshold
};

// One valid GT instance.
struct InstanceScore {
  int scene_id = 0, im_id = 0, obj_id = 0, gt_id = 0;
  double visib_fract = -1;           // from scene_gt_info.json, −1 when unknown
  double add_s_m = 0;                // ADD-S of the estimate assigned to it on ADD-S (+∞: none)
  double add_or_adds_m = 0;          // ADD(-S) likewise
  bool add_or_adds_correct = false;  // matched at ADD(-S)/d < 0.1 (BOP matching)
  int add_or_adds_result = -1;       // index in `results` of the estimate matched there (−1: none)
  double proj_px = 0;                // proj of the estimate assigned on proj (+∞: none)
  bool proj_correct = false;         // matched at proj < proj_threshold_px
  // Mean ‖voted field − true field‖ of the estimate assigned on ADD-S (+∞: none, or no
  // keypoints given for it).
  double keypoint_error_m = 0;
};

struct ObjectEvaluation {
  int obj_id = 0;
  bool symmetric = false;  // scored with ADD-S in ADD(-S)
  double diameter_m = 0;
  int instances = 0;                                    // valid GT instances (targets)
  int estimates = 0;                                    // estimates scored
  double add_s_auc = 0;                                 // percent
  double add_or_adds_auc = 0;                           // percent
  double add_or_adds_accuracy = 0;                      // ADD(-S) < 0.1 d, fraction of instances
  double proj_accuracy = 0;                             // proj < proj_threshold_px, fraction of instances
  double keypoint_error_mean_m = 0;                     // over instances with a finite keypoint error
  int keypoint_instances = 0;                           // those instances
  double ar_vsd = 0, ar_mssd = 0, ar_mspd = 0, ar = 0;  // per-object recalls averaged, in [0, 1]
};

struct EvaluationReport {
  int images = 0;          // images with at least one target
  int targets = 0;         // (image, object) targets
  int instances = 0;       // valid GT instances = the n of every figure
  int results_read = 0;    // estimates given
  int results_scored = 0;  // estimates kept (top inst_count of a target)
  int results_unused = 0;  // the rest
  bool targets_from_file = false;
  std::vector<int> symmetric_obj_ids;  // as used

  std::vector<InstanceScore> instance_scores;  // in (scene, image, object, gt_id) order
  std::vector<ObjectEvaluation> objects;       // ascending obj_id

  // "All": every instance pooled into one list (PoseCNN; what the papers report).
  double add_s_auc_all = 0, add_or_adds_auc_all = 0;
  // "Average": the mean of the per-object AUCs.
  double add_s_auc_average = 0, add_or_adds_auc_average = 0;
  double add_or_adds_accuracy = 0;  // pooled ADD(-S) < 0.1 d, fraction
  double proj_accuracy = 0;         // pooled proj < proj_threshold_px, fraction
  double keypoint_error_mean_m = 0; // pooled over instances with a finite keypoint error
  int keypoint_instances = 0;
  BopScores bop;                    // pooled recalls, AR_VSD, AR_MSSD, AR_MSPD, AR (BOP's dataset score)
  bool vsd_computed = true;
};

// Scores `results` against `dataset` (opened on the split to score). Errors: kNotFound /
// kParseError / kInvalidArgument from the dataset (a target image without annotations or
// depth, a model that cannot be read; the message names the file), kInvalidArgument when a
// targets file names an object that models_info.json does not list.
util::Result<EvaluationReport> EvaluateBopResults(const io::BopDataset& dataset, std::span<const io::BopResult> results,
                                                  const EvaluationOptions& options = {});

// The accuracy–threshold curve behind the YCB-Video AUC: for each threshold t the fraction of
// `distances_m` that are < t (a missed instance, +∞, never is). Thresholds from 0 to max_m in
// `steps` equal steps (steps + 1 values).
struct AccuracyCurve {
  std::vector<double> thresholds_m;
  std::vector<double> accuracy;  // in [0, 1]
};
AccuracyCurve ComputeAccuracyCurve(std::span<const double> distances_m, double max_m = 0.1, int steps = 100);

}  // namespace posevote::eval
