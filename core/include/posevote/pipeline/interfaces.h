// The abstract interfaces of the torch-free plugin kinds (docs/architecture.md §2). The learned kinds
// (backbone, fusion, head) are in posevote/nn/interfaces.h.
//
// Every implementation must be safe to call concurrently through const methods: one composed
// pipeline may serve several threads, so per-call scratch lives on the stack, never in members.
#pragma once

#include <string_view>

#include "posevote/pipeline/types.h"
#include "posevote/plugin/plugin.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

// kind "predictor": Observation → FieldPrediction (learned network, oracle, replay).
class FieldPredictor : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "predictor";
  ~FieldPredictor() override;
  // Fields for every sampled point of `observation`. `frame` gives access to metadata (and,
  // for the oracle, ground truth); `objects` the models of the objects that may appear.
  virtual util::Result<FieldPrediction> Predict(const Frame& frame, const Observation& observation,
                                                const ObjectSet& objects) const = 0;
};

// kind "voter": the votes of one object → one position per field.
class Voter : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "voter";
  ~Voter() override;
  // Errors: kInvalidArgument for malformed input (mismatched sizes), kDegenerate when no field
  // can be voted (no points). Per-field problems go to Keypoints::field_status.
  virtual util::Result<Keypoints> Vote(const VoteInput& input) const = 0;
};

// kind "solver": model points (object frame) + voted points (camera frame) → cam_from_obj.
class PoseSolver : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "solver";
  ~PoseSolver() override;
  // `model_points` and `keypoints.positions` are F × 3 and correspond row by row; fields whose
  // status is not OK are left out. Errors: kDegenerate for fewer than 3 usable points or
  // collinear points.
  virtual util::Result<geometry::Rigid3d> Solve(const Points3d& model_points, const Keypoints& keypoints) const = 0;
};

// What a refiner gets: the initial pose and everything it may use to improve it.
struct RefineInput {
  geometry::Rigid3d cam_from_obj;  // initial pose
  const Points3d* model_points = nullptr;  // F × 3 fields (object frame)
  const Keypoints* keypoints = nullptr;    // voted fields (camera frame)
  const VoteInput* votes = nullptr;        // the object's observed points and votes
  const ObjectModel* model = nullptr;      // model surface (for point-to-plane / ICP)
};

struct RefineResult {
  geometry::Rigid3d cam_from_obj;
  std::string report;  // one-line summary (e.g. the Ceres summary's BriefReport)
  int iterations = 0;
};

// kind "refiner": initial pose → refined pose.
class PoseRefiner : public plugin::Plugin {
 public:
  static constexpr std::string_view kKind = "refiner";
  ~PoseRefiner() override;
  virtual util::Result<RefineResult> Refine(const RefineInput& input) const = 0;
};

}  // namespace posevote::pipeline
