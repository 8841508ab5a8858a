// predictor/replay: the fields a network already produced (in PyTorch, say), read back per frame
// from an .npz written with numpy (posevote.replay.write_frame / save_outputs, docs/python.md
// "Replay"), so that a voter swap runs over a whole dataset with no network in C++.
//
// The file of a frame of a BOP split (Frame::scene_dir, scene_id, im_id): with `dir` empty,
// ROOT/SPLIT/SCENE/replay/IMAGE.npz (beside the scene's rgb/ and depth/); else
// DIR/SCENE/IMAGE.npz (6-digit ids). Its arrays (float: float32 or float64, read as float32;
// integer: int32, int64, uint8 or bool):
//   points        (N, 3) float   the network's points, camera frame, metres (the pipeline votes
//                                with these, not with its own preprocessed points)
//   labels        (N,) integer   class per point; or
//   label_scores  (N, C) float   per-class scores (logits): label = the arg max, its score the
//                                softmax probability (exactly one of labels, label_scores)
//   class_ids     (C,) integer   optional: the BOP object id of each class (0 = background);
//                                without it class c is object c
//   kp_offsets    (K, N, 3) float  keypoint offsets, point − keypoint (the references' sign), m
//   ctr_offsets   (N, 3) float   center offsets (required with center: true)
//   confidences   (K + 1, N) float  optional, in [0, 1]: per field (the center last when the file
//                                has ctr_offsets, else (K, N)); without it every vote weighs 1
//   scene_id, im_id  integer scalars: must be the frame's
// Errors name the file and the array: kNotFound for a missing file, kParseError (damaged file),
// kFailedPrecondition (a frame that is not a BOP dataset frame), kInvalidArgument (a missing
// array, a wrong shape or type, non-finite points or offsets, a confidence outside [0, 1], a
// label outside the classes, ids that are not the frame's). Thread-safe (reads one file per call).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "posevote/config/schema.h"
#include "posevote/pipeline/interfaces.h"

namespace posevote::predictors {

class ReplayPredictor : public pipeline::FieldPredictor {
 public:
  struct Options {
    std::string dir;               // "" = SCENE_DIR/replay/IMAGE.npz; else DIR/SCENE/IMAGE.npz
    bool center = true;            // replay the center field (ctr_offsets) too
    bool directions_only = false;  // the offsets are directions only (DFTr's unit vectors)
  };
  static config::OptionsSchema<Options> Schema();

  explicit ReplayPredictor(const Options& options) : options_(options) {}

  // The file `frame` is read from.
  util::Result<std::filesystem::path> FileOf(const pipeline::Frame& frame) const;

  util::Result<pipeline::FieldPrediction> Predict(const pipeline::Frame& frame,
                                                  const pipeline::Observation& observation,
                                                  const pipeline::ObjectSet& objects) const override;
  std::vector<std::string> Provides() const override;

 private:
  Options options_;
};

}  // namespace posevote::predictors
