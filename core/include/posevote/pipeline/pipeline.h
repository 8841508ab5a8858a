// Pipeline: the stages of ARCHITECTURE §1 composed from a validated config.
//
//   Frame ─preprocess→ Observation ─predictor→ FieldPrediction ─(mask filter)→ per object
//   VoteInput ─voter→ Keypoints ─solver→ pose ─(refiner)→ PoseEstimate
//
// The mask filter (pipeline/mask_filter.h), when enabled and the prediction has a center field,
// votes each class's center with the pipeline's voter and relabels points by it.
// Compose() resolves each stage's plugin through the registry and checks, before the first
// frame, that each stage can feed the next (a voter that needs offset magnitudes behind a
// predictor that gives only directions is refused, naming both stages). A composed Pipeline is
// immutable: Run() is const and may be called from several threads on different frames.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "posevote/pipeline/config.h"
#include "posevote/pipeline/interfaces.h"
#include "posevote/pipeline/types.h"
#include "posevote/plugin/registry.h"
#include "posevote/util/diagnostics.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

struct FrameResult {
  std::vector<PoseEstimate> poses;  // one per object found, sorted by obj_id
  FieldPrediction prediction;       // the predictor's output (after the mask filter)
  StageTimings timings;             // preprocess, predict, mask_filter, then vote/solve/refine summed over objects
};

class Pipeline {
 public:
  // Errors go to diagnostics (with the marks of the config nodes involved); nullptr on error.
  static std::unique_ptr<Pipeline> Compose(const PipelineOptions& options, const plugin::Registry& registry,
                                           util::Diagnostics& diagnostics);

  // Frame → Observation (core/geometry): optional hole filling, back-projection, seeded point
  // sampling, normals and the kNN pyramid, as preprocess options say.
  util::Result<Observation> Preprocess(const Frame& frame) const;
  // The whole path for one frame.
  util::Result<FrameResult> Run(const Frame& frame, const ObjectSet& objects) const;
  // Everything after preprocessing (for callers that preprocess themselves).
  util::Result<FrameResult> RunObservation(const Frame& frame, const Observation& observation,
                                           const ObjectSet& objects) const;
  // Vote → solve → refine for one object's votes.
  PoseEstimate EstimatePose(const VoteInput& votes, const ObjectModel& model, bool has_center) const;
  // The same with another voter (a voter swap on the same fields: the solver and refiner stay).
  PoseEstimate EstimatePose(const VoteInput& votes, const ObjectModel& model, bool has_center,
                            const Voter& voter) const;
  // A voter for EstimatePose(…, voter) from a resolved component, checked as Compose checks the
  // pipeline's own (the predictor must feed it, it must feed the solver); errors go to
  // diagnostics at the component's mark under `path`; nullptr on error.
  std::unique_ptr<Voter> CreateVoter(const config::ComponentConfig& component, const std::string& path,
                                     const plugin::Registry& registry, util::Diagnostics& diagnostics) const;

  const PipelineOptions& options() const { return options_; }
  const FieldPredictor& predictor() const { return *predictor_; }
  const Voter& voter() const { return *voter_; }
  const PoseSolver& solver() const { return *solver_; }
  const PoseRefiner* refiner() const { return refiner_.get(); }

 private:
  Pipeline() = default;
  PipelineOptions options_;
  std::unique_ptr<FieldPredictor> predictor_;
  std::unique_ptr<Voter> voter_;
  std::unique_ptr<PoseSolver> solver_;
  std::unique_ptr<PoseRefiner> refiner_;
};

// Frame → Observation with the given preprocess options (what Pipeline::Preprocess runs; the
// trainer calls it with a per-sample sampling seed).
util::Result<Observation> PreprocessFrame(const Frame& frame, const PreprocessOptions& options);

// The vote input made of the given rows (in that order) of per-point points, offsets (one
// matrix per field) and weights (one vector per field, or none).
VoteInput GatherVotes(int obj_id, bool offsets_have_magnitude, const Points3f& points,
                      const std::vector<Points3f>& offsets, const std::vector<Eigen::VectorXf>& weights,
                      std::span<const int> rows);

// Splits a prediction into per-object vote inputs (points with label == obj_id).
std::vector<VoteInput> SplitByObject(const FieldPrediction& prediction, const Points3f& points);

}  // namespace posevote::pipeline
