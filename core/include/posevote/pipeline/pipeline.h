// Pipeline: the stages of docs/architecture.md §1 composed from a validated config.
//
//   Frame ─preprocess→ Observation ─predictor→ FieldPrediction ─(mask filter)→ per object
//   VoteInput ─voter→ Keypoints ─solver→ pose ─(refiner)→ PoseEstimate
//
// The mask filter (pipeline/mask_filter.h), when enabled and the prediction has a center field,
// votes each class's center with the pipeline's voter and relabels points by it; with
// instances.max > 1 it relabels them by the instance modes of SplitByInstance instead.
// Compose() resolves each stage's plugin through the registry and checks, before the first
// frame, that each stage can feed the next (a voter that needs offset magnitudes behind a
// predictor that gives only directions is refused, naming both stages). CheckStages() makes the
// same checks from the capabilities the plugins declare (their manifests) without creating any
// stage, so `posevote check-config` opens no library. A composed Pipeline is
// immutable: Run() is const and may be called from several threads on different frames.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <map>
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

// The votes of one object instance and how strongly the frame supports it: 1 for one instance
// per class, else its cluster's points ÷ the largest cluster's of the same object (so that BOP's
// "top inst_count estimates by score" prefers the well-supported instances).
struct ObjectVotes {
  VoteInput votes;
  double support = 1.0;
  // The instance's MeanShift mode (SplitByInstance; camera frame, m), the center the mask filter
  // relabels points by with instances.max > 1; NaN for a one-per-object input.
  Eigen::Vector3d center = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
};

struct FrameResult {
  // One per object found (per instance with instances.max > 1), by obj_id (an object's
  // instances by decreasing support).
  std::vector<PoseEstimate> poses;
  FieldPrediction prediction;       // the predictor's output (after the mask filter)
  std::vector<ObjectVotes> votes;   // the vote inputs (SplitVotes) the poses were estimated from
  StageTimings timings;             // preprocess, predict, mask_filter, then vote/solve/refine summed over objects
};

// The fit checks of Compose (each stage provides what the next requires; the preprocess builds
// what the predictor needs; instances.max has the center field it clusters), made from the
// capabilities the stages' plugins declare (plugin::PluginInfo::capabilities: from their
// registration, or read from their manifests) for the config's params: nothing is created and no
// library opened. Errors go to diagnostics with the same messages as Compose's (an unknown key is
// one). Returns the stages whose plugin declares no capabilities, "voter (voter/x, LIBRARY)":
// the links to them were not checked (Compose checks them).
std::vector<std::string> CheckStages(const PipelineOptions& options, const plugin::Registry& registry,
                                     util::Diagnostics& diagnostics);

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
  // The vote inputs of a prediction (after the mask filter): one per labelled object
  // (SplitByObject), or with `instances.max` > 1 one per instance of each object with a model in
  // `objects`: SplitByInstance with that object's diameter. The pipeline's own voter and a
  // compared one (experiment.h) vote the same inputs.
  std::vector<ObjectVotes> SplitVotes(const FieldPrediction& prediction, const Points3f& points,
                                      const ObjectSet& objects) const;
  // EstimatePose for each input with a model in `objects` (the others are skipped: a label of an
  // object without a model), in input order; each pose's score × its input's support.
  std::vector<PoseEstimate> EstimatePoses(std::span<const ObjectVotes> inputs, const ObjectSet& objects,
                                          bool has_center, const Voter& voter) const;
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

// What a pipeline can say about the objects before the first frame: a predictor built for a
// fixed set of classes (params.num_classes = C: class c is object id c for 0 < c < C, 0 is the
// background, as predictor/learned's segmentation head) that knows none of `objects` can find
// none of them. Returns the warning ("the network (predictor/learned, num_classes 7) knows
// objects 1-6; none of the dataset's objects (12, 13) is among them: …"), or "" when some object
// is known or the predictor has no num_classes (predictor/oracle and predictor/replay take any).
std::string UnknownObjectsWarning(const PipelineOptions& options, const ObjectSet& objects);

// Likewise for a network built for one image size (params.image_width × image_height, as
// predictor/learned): the warning when the dataset's images are `width` × `height` and differ
// (every frame would be refused), or "".
std::string ImageSizeWarning(const PipelineOptions& options, int width, int height);

// Splits a prediction into per-object vote inputs (points with label == obj_id).
std::vector<VoteInput> SplitByObject(const FieldPrediction& prediction, const Points3f& points);

// Splits a prediction into vote inputs per instance (pipeline/instances.h): for each labelled
// object with a diameter in `diameter_m`, the predicted centers q_i = p_i − o_ctr,i of its points
// are clustered by ClusterCenters with h = options.bandwidth_rel × diameter; the clusters of at
// least options.min_points points, largest first and at most options.max, are its instances
// (the largest cluster alone when none is that large), each voted with its own points; points of
// the other clusters are not voted. Objects without a diameter are left out. The inputs come in
// obj_id order, then by decreasing cluster size. Needs the center field with magnitudes
// (Pipeline::Compose checks it); a prediction without them gives SplitByObject's inputs.
std::vector<ObjectVotes> SplitByInstance(const FieldPrediction& prediction, const Points3f& points,
                                         const std::map<int, double>& diameter_m, const InstanceOptions& options);

}  // namespace posevote::pipeline
