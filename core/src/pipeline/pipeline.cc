#include "posevote/pipeline/pipeline.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <thread>

#include "posevote/geometry/depth.h"
#include "posevote/geometry/fill.h"
#include "posevote/geometry/normals.h"
#include "posevote/geometry/pyramid.h"
#include "posevote/pipeline/mask_filter.h"
#include "posevote/util/strings.h"
#include "posevote/util/timer.h"

namespace posevote::pipeline {

namespace {

// Creates the plugin named by a resolved component, reporting failures at its mark.
template <typename Interface>
std::unique_ptr<Interface> CreateStage(const config::ComponentConfig& component, const std::string& path,
                                       const plugin::Registry& registry, util::Diagnostics& diagnostics) {
  auto created = registry.Create<Interface>(component.type, component.params);
  if (!created.ok()) {
    diagnostics.Error(component.mark, path, created.status().message());
    return nullptr;
  }
  return std::move(created).value();
}

// What a component nested in a stage's params (a predictor's fusion block) requires of the
// preprocess, as its plugin declares it.
struct NestedNeed {
  std::string word;
  std::string key;   // the nested component's plugin
  std::string path;  // where it is in the config
};

// One stage as the fit checks see it: its key, where it is in the config, what it gives the next
// stage and needs from the one before, and what its nested components need.
struct StageFit {
  std::string key;
  std::string path;
  util::SourceMark mark;
  std::vector<std::string> provides;
  std::vector<std::string> requires_;
  std::vector<NestedNeed> nested;
};

std::string StageWords(const std::vector<std::string>& words) {
  return words.empty() ? std::string("nothing") : util::Join(words, ", ");
}

bool HasWord(const std::vector<std::string>& words, std::string_view word) {
  return std::find(words.begin(), words.end(), word) != words.end();
}

// The stage from its plugin's declared capabilities; nullopt when the plugin declares none.
std::optional<StageFit> DeclaredStage(const config::ComponentConfig& component, const std::string& path,
                                   const plugin::PluginInfo& info) {
  if (!info.capabilities.declared) return std::nullopt;
  const config::ConfigNode params = info.schema->WithDefaults(component.params);
  return StageFit{info.key, path, component.mark, info.capabilities.ProvidesFor(params),
               info.capabilities.RequiresFor(params), {}};
}

// The requirements of every component nested in `params` (at `path`): a map whose `type` names a
// registered plugin that declares capabilities, evaluated on its `params` with their defaults,
// and of the components nested in those, depth first.
void AddNestedNeeds(const config::ConfigNode& params, const std::string& path, const plugin::Registry& registry,
                    std::vector<NestedNeed>& needs) {
  if (params.is_sequence()) {
    for (std::size_t i = 0; i < params.items().size(); ++i) {
      AddNestedNeeds(params.items()[i], config::ItemPath(path, i), registry, needs);
    }
    return;
  }
  if (!params.is_map()) return;
  const config::ConfigNode* type = params.Find("type");
  const plugin::PluginInfo* info = type != nullptr && type->is_scalar() ? registry.Find(type->scalar()) : nullptr;
  if (info != nullptr && info->capabilities.declared) {
    const config::ConfigNode* nested = params.Find("params");
    const config::ConfigNode resolved =
        info->schema->WithDefaults(nested != nullptr ? *nested : config::ConfigNode::Map());
    for (std::string& word : info->capabilities.RequiresFor(resolved)) needs.push_back({std::move(word), info->key, path});
  }
  for (const config::ConfigEntry& entry : params.entries()) {
    AddNestedNeeds(entry.value, config::ChildPath(path, entry.key), registry, needs);
  }
}

// `stage` with the needs of the components nested in its params.
StageFit WithNestedNeeds(StageFit stage, const config::ComponentConfig& component, const plugin::Registry& registry) {
  AddNestedNeeds(component.params, config::ChildPath(stage.path, "params"), registry, stage.nested);
  return stage;
}

// The stage from a created instance; an error when its plugin declares other capabilities for
// these params than the instance reports (the declaration is what check-config reads from the
// manifest, so the two must agree).
StageFit InstanceStage(const plugin::Plugin& instance, const config::ComponentConfig& component, const std::string& path,
                    const plugin::Registry& registry, util::Diagnostics& diagnostics) {
  StageFit stage{instance.key(), path, component.mark, instance.Provides(), instance.Requires(), {}};
  const plugin::PluginInfo* info = registry.Find(instance.key());
  if (info == nullptr) return stage;
  const std::optional<StageFit> declared = DeclaredStage(component, path, *info);
  if (declared && (declared->provides != stage.provides || declared->requires_ != stage.requires_)) {
    diagnostics.Error(component.mark, path,
                      "'" + stage.key + "' (" + path + "): the instance provides " + StageWords(stage.provides) +
                          " and requires " + StageWords(stage.requires_) + ", but its plugin declares that it provides " +
                          StageWords(declared->provides) + " and requires " + StageWords(declared->requires_) +
                          " (its registration's capabilities, recorded in its manifest); fix the plugin's "
                          "registration and rebuild it");
  }
  return WithNestedNeeds(std::move(stage), component, registry);
}

// Reports every capability `consumer` requires that `producer` does not provide.
void CheckFeeds(const StageFit& producer, const StageFit& consumer, util::Diagnostics& diagnostics) {
  for (const std::string& need : consumer.requires_) {
    if (HasWord(producer.provides, need)) continue;
    diagnostics.Error(consumer.mark, consumer.path,
                      "'" + consumer.key + "' (" + consumer.path + ") needs '" + need + "', which '" + producer.key +
                          "' (" + producer.path + ") does not provide; it provides: " + StageWords(producer.provides));
  }
}

// What the predictor needs of the preprocess and what instances.max needs of the predictor.
void CheckPredictorFits(const StageFit& predictor, const PipelineOptions& options, util::Diagnostics& diagnostics) {
  // What the predictor's nested blocks need the preprocess to build: the words it provides.
  std::vector<std::string> preprocess;
  if (options.preprocess.pyramid.fusion_indices) preprocess.emplace_back(plugin::capability::kFusionIndices);
  for (const NestedNeed& need : predictor.nested) {
    if (HasWord(preprocess, need.word)) continue;
    preprocess.push_back(need.word);  // one error per missing word, at its first block
    const std::string fix = need.word == plugin::capability::kFusionIndices
                                ? "the preprocess does not build them (preprocess.pyramid.fusion_indices: false): "
                                  "set preprocess.pyramid.fusion_indices: true"
                                : "no preprocess option provides it";
    diagnostics.Error(options.predictor.mark, "predictor",
                      "'" + predictor.key + "' (predictor) has a block '" + need.key + "' (" + need.path +
                          "), which requires '" + need.word + "'; " + fix);
  }
  if (options.instances.max > 1) {
    // The instances are clusters of the predicted centers p − o_ctr: the center field and its length.
    for (const std::string_view need : {plugin::capability::kCenter, plugin::capability::kOffsetMagnitude}) {
      if (HasWord(predictor.provides, need)) continue;
      diagnostics.Error(options.predictor.mark, "instances.max",
                        "instances.max " + std::to_string(options.instances.max) +
                            " clusters the predicted object centers, which needs '" + std::string(need) + "'; '" +
                            predictor.key + "' (predictor) does not provide it; it provides: " +
                            StageWords(predictor.provides));
    }
  }
}

// Every fit check between the stages present (a missing one, std::nullopt, is skipped).
void CheckFit(const PipelineOptions& options, const std::optional<StageFit>& predictor, const std::optional<StageFit>& voter,
              const std::optional<StageFit>& solver, const std::optional<StageFit>& refiner, util::Diagnostics& diagnostics) {
  if (predictor) CheckPredictorFits(*predictor, options, diagnostics);
  if (predictor && voter) CheckFeeds(*predictor, *voter, diagnostics);
  if (voter && solver) CheckFeeds(*voter, *solver, diagnostics);
  if (solver && refiner) CheckFeeds(*solver, *refiner, diagnostics);
}

}  // namespace

std::vector<std::string> CheckStages(const PipelineOptions& options, const plugin::Registry& registry,
                                     util::Diagnostics& diagnostics) {
  std::vector<std::string> unchecked;
  bool known = true;
  const auto declared = [&](const config::ComponentConfig& component, const std::string& path) -> std::optional<StageFit> {
    const plugin::PluginInfo* info = registry.Find(component.type);
    if (info == nullptr) {
      diagnostics.Error(component.mark, path, registry.UnknownKey(component.type).message());
      known = false;
      return std::nullopt;
    }
    std::optional<StageFit> stage = DeclaredStage(component, path, *info);
    if (!stage) {
      unchecked.push_back(path + " (" + info->key + ", " + info->library + ")");
      return stage;
    }
    return WithNestedNeeds(std::move(*stage), component, registry);
  };
  const std::optional<StageFit> predictor = declared(options.predictor, "predictor");
  const std::optional<StageFit> voter = declared(options.voter, "voter");
  const std::optional<StageFit> solver = declared(options.solver, "solver");
  const std::optional<StageFit> refiner =
      options.refiner.type.empty() ? std::nullopt : declared(options.refiner, "refiner");
  if (known) CheckFit(options, predictor, voter, solver, refiner, diagnostics);
  return unchecked;
}

std::unique_ptr<Pipeline> Pipeline::Compose(const PipelineOptions& options, const plugin::Registry& registry,
                                            util::Diagnostics& diagnostics) {
  std::unique_ptr<Pipeline> p(new Pipeline());
  p->options_ = options;
  p->predictor_ = CreateStage<FieldPredictor>(options.predictor, "predictor", registry, diagnostics);
  p->voter_ = CreateStage<Voter>(options.voter, "voter", registry, diagnostics);
  p->solver_ = CreateStage<PoseSolver>(options.solver, "solver", registry, diagnostics);
  if (!options.refiner.type.empty()) {
    p->refiner_ = CreateStage<PoseRefiner>(options.refiner, "refiner", registry, diagnostics);
    if (p->refiner_ == nullptr) return nullptr;
  }
  if (p->predictor_ == nullptr || p->voter_ == nullptr || p->solver_ == nullptr) return nullptr;

  const std::size_t errors_before = diagnostics.num_errors();
  const StageFit predictor = InstanceStage(*p->predictor_, options.predictor, "predictor", registry, diagnostics);
  const StageFit voter = InstanceStage(*p->voter_, options.voter, "voter", registry, diagnostics);
  const StageFit solver = InstanceStage(*p->solver_, options.solver, "solver", registry, diagnostics);
  std::optional<StageFit> refiner;
  if (p->refiner_) refiner = InstanceStage(*p->refiner_, options.refiner, "refiner", registry, diagnostics);
  CheckFit(options, predictor, voter, solver, refiner, diagnostics);
  if (diagnostics.num_errors() > errors_before) return nullptr;
  return p;
}

util::Result<Observation> Pipeline::Preprocess(const Frame& frame) const {
  return PreprocessFrame(frame, options_.preprocess);
}

util::Result<Observation> PreprocessFrame(const Frame& frame, const PreprocessOptions& pre) {
  const int num_threads =
      pre.num_threads > 0 ? pre.num_threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  cv::Mat depth = frame.depth;
  if (pre.fill_holes) {
    auto filled = geometry::FillDepthHoles(frame.depth);
    if (!filled.ok()) return filled.status();
    depth = std::move(filled).value();
  }
  auto xyz = geometry::BackProject(depth, frame.camera);
  if (!xyz.ok()) return xyz.status();
  auto pixels = geometry::SampleValidPixels(depth, pre.num_points, static_cast<std::uint64_t>(pre.seed));
  if (!pixels.ok()) return pixels.status();

  Observation obs;
  obs.width = frame.depth.cols;
  obs.height = frame.depth.rows;
  obs.xyz_map = std::move(xyz).value();
  const std::vector<int>& idx = pixels.value();
  const int n = static_cast<int>(idx.size());
  obs.points.resize(n, 3);
  obs.pixel_index.resize(n);
  const bool has_rgb = !frame.rgb.empty() && frame.rgb.type() == CV_8UC3 && frame.rgb.size() == frame.depth.size();
  if (has_rgb) obs.colors.resize(n, 3);
  const bool has_labels =
      !frame.label_map.empty() && frame.label_map.type() == CV_32SC1 && frame.label_map.size() == frame.depth.size();
  if (has_labels) obs.gt_labels.resize(n);
  const bool has_instances = !frame.instance_map.empty() && frame.instance_map.type() == CV_32SC1 &&
                             frame.instance_map.size() == frame.depth.size();
  if (has_instances) obs.gt_instances.resize(n);
  for (int i = 0; i < n; ++i) {
    const int row = idx[i] / obs.width;
    const int col = idx[i] % obs.width;
    const cv::Vec3f& x = obs.xyz_map.at<cv::Vec3f>(row, col);
    obs.points.row(i) << x[0], x[1], x[2];
    obs.pixel_index[i] = idx[i];
    if (has_rgb) {
      const cv::Vec3b& c = frame.rgb.at<cv::Vec3b>(row, col);
      obs.colors.row(i) << c[0], c[1], c[2];
    }
    if (has_labels) obs.gt_labels[i] = frame.label_map.at<int>(row, col);
    if (has_instances) obs.gt_instances[i] = frame.instance_map.at<int>(row, col);
  }

  if (pre.normals != NormalEstimator::kNone) {
    auto normal_map = pre.normals == NormalEstimator::kPcl
                          ? geometry::PclIntegralImageNormals(obs.xyz_map)
                          : geometry::ReferenceNormals(depth, frame.camera, {}, num_threads);
    if (!normal_map.ok()) return normal_map.status();
    obs.normal_map = std::move(normal_map).value();
    obs.normals = geometry::GatherNormals(obs.normal_map, obs.pixel_index);
  }
  auto pyramid = geometry::BuildPointPyramid(obs.points, pre.pyramid, obs.xyz_map, num_threads);
  if (!pyramid.ok()) return pyramid.status();
  obs.pyramid = std::move(pyramid).value();
  return obs;
}

VoteInput GatherVotes(int obj_id, bool offsets_have_magnitude, const Points3f& points,
                      const std::vector<Points3f>& offsets, const std::vector<Eigen::VectorXf>& weights,
                      std::span<const int> rows) {
  VoteInput in;
  in.obj_id = obj_id;
  in.offsets_have_magnitude = offsets_have_magnitude;
  const int m = static_cast<int>(rows.size());
  in.points.resize(m, 3);
  for (int j = 0; j < m; ++j) in.points.row(j) = points.row(rows[j]);
  for (std::size_t f = 0; f < offsets.size(); ++f) {
    Points3f off(m, 3);
    for (int j = 0; j < m; ++j) off.row(j) = offsets[f].row(rows[j]);
    in.offsets.push_back(std::move(off));
    if (!weights.empty()) {
      Eigen::VectorXf w(m);
      for (int j = 0; j < m; ++j) w[j] = weights[f][rows[j]];
      in.weights.push_back(std::move(w));
    }
  }
  return in;
}

std::vector<VoteInput> SplitByObject(const FieldPrediction& prediction, const Points3f& points) {
  std::map<int, std::vector<int>> members;
  for (int i = 0; i < prediction.num_points(); ++i) {
    if (prediction.labels[i] > 0) members[prediction.labels[i]].push_back(i);
  }
  std::vector<VoteInput> inputs;
  for (const auto& [obj_id, rows] : members) {
    inputs.push_back(GatherVotes(obj_id, prediction.offsets_have_magnitude, points, prediction.offsets,
                                 prediction.confidences, rows));
  }
  return inputs;
}

namespace {

// An int param of the predictor, when it has one.
std::optional<std::int64_t> PredictorIntParam(const PipelineOptions& options, std::string_view key) {
  const config::ConfigNode& params = options.predictor.params;
  const config::ConfigNode* node = params.is_map() ? params.Find(key) : nullptr;
  return node != nullptr && node->is_scalar() ? node->AsInt() : std::nullopt;
}

// SplitByObject's inputs, each with support 1.
std::vector<ObjectVotes> OnePerObject(const FieldPrediction& prediction, const Points3f& points) {
  std::vector<ObjectVotes> out;
  for (VoteInput& votes : SplitByObject(prediction, points)) out.push_back({std::move(votes), 1.0});
  return out;
}

}  // namespace

std::string ImageSizeWarning(const PipelineOptions& options, int width, int height) {
  const std::optional<std::int64_t> w = PredictorIntParam(options, "image_width");
  const std::optional<std::int64_t> h = PredictorIntParam(options, "image_height");
  if (!w || !h || (*w == width && *h == height)) return "";
  return "the network (" + options.predictor.type + ") is built for " + std::to_string(*w) + "×" + std::to_string(*h) +
         " images, the dataset's are " + std::to_string(width) + "×" + std::to_string(height) +
         ": it will refuse every frame; use a config built for " + std::to_string(width) + "×" + std::to_string(height) +
         " (e.g. --set predictor.params.image_width=" + std::to_string(width) +
         " --set predictor.params.image_height=" + std::to_string(height) + " with weights trained at that size)";
}

std::string UnknownObjectsWarning(const PipelineOptions& options, const ObjectSet& objects) {
  const std::optional<std::int64_t> num_classes = PredictorIntParam(options, "num_classes");
  if (!num_classes || objects.empty()) return "";
  std::vector<std::string> ids;
  for (const auto& [obj_id, model] : objects) {
    if (obj_id > 0 && obj_id < *num_classes) return "";
    ids.push_back(std::to_string(obj_id));
  }
  const std::string known = *num_classes <= 1   ? std::string("no object")
                            : *num_classes == 2 ? std::string("object 1")
                                                : "objects 1-" + std::to_string(*num_classes - 1);
  return "the network (" + options.predictor.type + ", num_classes " + std::to_string(*num_classes) + ") knows " +
         known + "; none of the dataset's objects (" + util::Join(ids, ", ") +
         ") is among them, so it will find none: train it on these objects (posevote train), or use a network "
         "trained on them";
}

std::vector<ObjectVotes> SplitByInstance(const FieldPrediction& prediction, const Points3f& points,
                                         const std::map<int, double>& diameter_m, const InstanceOptions& options) {
  std::vector<ObjectVotes> out;
  const int center = prediction.num_keypoints;
  const bool clusterable = prediction.has_center && prediction.offsets_have_magnitude &&
                           static_cast<int>(prediction.offsets.size()) > center &&
                           prediction.offsets[static_cast<std::size_t>(center)].rows() == points.rows();
  if (!clusterable) return OnePerObject(prediction, points);
  std::map<int, std::vector<int>> members;
  for (int i = 0; i < prediction.num_points(); ++i) {
    if (prediction.labels[i] > 0) members[prediction.labels[i]].push_back(i);
  }
  const Points3f& center_offsets = prediction.offsets[static_cast<std::size_t>(center)];
  for (const auto& [obj_id, rows] : members) {
    const auto diameter = diameter_m.find(obj_id);
    if (diameter == diameter_m.end() || !(diameter->second > 0)) continue;
    Points3d centers(static_cast<Eigen::Index>(rows.size()), 3);
    for (std::size_t j = 0; j < rows.size(); ++j) {
      centers.row(static_cast<Eigen::Index>(j)) =
          (points.row(rows[j]) - center_offsets.row(rows[j])).cast<double>();
    }
    const CenterClusters clusters = ClusterCenters(centers, options.bandwidth_rel * diameter->second);
    if (clusters.modes.empty()) continue;
    // Clusters are largest first: the instances are a prefix (at least the largest).
    std::size_t kept = 1;
    while (kept < clusters.modes.size() && static_cast<int>(kept) < options.max &&
           clusters.members[kept] >= options.min_points) {
      ++kept;
    }
    for (std::size_t k = 0; k < kept; ++k) {
      std::vector<int> instance_rows;
      for (std::size_t j = 0; j < rows.size(); ++j) {
        if (clusters.assignment[j] == static_cast<int>(k)) instance_rows.push_back(rows[j]);
      }
      out.push_back({GatherVotes(obj_id, prediction.offsets_have_magnitude, points, prediction.offsets,
                                 prediction.confidences, instance_rows),
                     static_cast<double>(clusters.members[k]) / static_cast<double>(clusters.members[0]),
                     clusters.modes[k]});
    }
  }
  return out;
}

namespace {

// A solver's or refiner's failure as the pose's status: the same code, the message prefixed with
// the stage and the object ("solver/kabsch (object 3): rigid fit needs at least 3 ..."), since
// these stages see only keypoints and cannot name the object themselves.
util::Status StageStatus(const plugin::Plugin& stage, int obj_id, const util::Status& status) {
  return {status.code(), stage.key() + " (object " + std::to_string(obj_id) + "): " + status.message()};
}

}  // namespace

std::unique_ptr<Voter> Pipeline::CreateVoter(const config::ComponentConfig& component, const std::string& path,
                                             const plugin::Registry& registry, util::Diagnostics& diagnostics) const {
  std::unique_ptr<Voter> voter = CreateStage<Voter>(component, path, registry, diagnostics);
  if (voter == nullptr) return nullptr;
  const std::size_t errors_before = diagnostics.num_errors();
  const StageFit stage = InstanceStage(*voter, component, path, registry, diagnostics);
  // The pipeline's own stages were checked against their declarations when it was composed.
  const StageFit predictor{predictor_->key(), "predictor", options_.predictor.mark, predictor_->Provides(),
                        predictor_->Requires(), {}};
  const StageFit solver{solver_->key(), "solver", options_.solver.mark, solver_->Provides(), solver_->Requires(), {}};
  CheckFeeds(predictor, stage, diagnostics);
  CheckFeeds(stage, solver, diagnostics);
  if (diagnostics.num_errors() > errors_before) return nullptr;
  return voter;
}

PoseEstimate Pipeline::EstimatePose(const VoteInput& votes, const ObjectModel& model, bool has_center) const {
  return EstimatePose(votes, model, has_center, *voter_);
}

PoseEstimate Pipeline::EstimatePose(const VoteInput& votes, const ObjectModel& model, bool has_center,
                                    const Voter& voter) const {
  PoseEstimate est;
  est.obj_id = votes.obj_id;
  util::Stopwatch watch;
  auto keypoints = voter.Vote(votes);
  est.timings.Add("vote", watch.ElapsedMs());
  if (!keypoints.ok()) {
    est.status = keypoints.status();
    return est;
  }
  est.keypoints = std::move(keypoints).value();
  const Points3d model_points = model.FieldPoints(has_center);
  if (model_points.rows() != est.keypoints.positions.rows()) {
    est.status = util::FailedPrecondition("object " + std::to_string(model.obj_id) + " has " +
                                          std::to_string(model_points.rows()) + " model fields but the voter returned " +
                                          std::to_string(est.keypoints.positions.rows()));
    return est;
  }
  watch.Restart();
  auto pose = solver_->Solve(model_points, est.keypoints);
  est.timings.Add("solve", watch.ElapsedMs());
  if (!pose.ok()) {
    est.status = StageStatus(*solver_, model.obj_id, pose.status());
    return est;
  }
  est.cam_from_obj = pose.value();
  if (refiner_) {
    watch.Restart();
    RefineInput in;
    in.cam_from_obj = est.cam_from_obj;
    in.model_points = &model_points;
    in.keypoints = &est.keypoints;
    in.votes = &votes;
    in.model = &model;
    auto refined = refiner_->Refine(in);
    est.timings.Add("refine", watch.ElapsedMs());
    if (!refined.ok()) {
      est.status = StageStatus(*refiner_, model.obj_id, refined.status());
      return est;
    }
    est.cam_from_obj = refined.value().cam_from_obj;
  }
  if (!est.cam_from_obj.ToMatrix().allFinite()) {
    est.status = util::Internal("the solved pose is not finite");
    return est;
  }
  // Score: the fraction of fields that voted cleanly.
  int ok_fields = 0;
  for (const util::Status& s : est.keypoints.field_status) ok_fields += s.ok() ? 1 : 0;
  est.score = est.keypoints.field_status.empty()
                  ? 1.0
                  : static_cast<double>(ok_fields) / static_cast<double>(est.keypoints.field_status.size());
  return est;
}

std::vector<ObjectVotes> Pipeline::SplitVotes(const FieldPrediction& prediction, const Points3f& points,
                                              const ObjectSet& objects) const {
  if (options_.instances.max <= 1) return OnePerObject(prediction, points);
  std::map<int, double> diameter_m;
  for (const auto& [obj_id, model] : objects) diameter_m[obj_id] = model.diameter;
  return SplitByInstance(prediction, points, diameter_m, options_.instances);
}

std::vector<PoseEstimate> Pipeline::EstimatePoses(std::span<const ObjectVotes> inputs, const ObjectSet& objects,
                                                  bool has_center, const Voter& voter) const {
  std::vector<PoseEstimate> poses;
  for (const ObjectVotes& input : inputs) {
    auto model = objects.find(input.votes.obj_id);
    if (model == objects.end()) continue;  // a label of an object we have no model for
    PoseEstimate est = EstimatePose(input.votes, model->second, has_center, voter);
    est.score *= input.support;
    poses.push_back(std::move(est));
  }
  return poses;
}

util::Result<FrameResult> Pipeline::RunObservation(const Frame& frame, const Observation& observation,
                                                   const ObjectSet& objects) const {
  FrameResult result;
  util::Stopwatch watch;
  auto prediction = predictor_->Predict(frame, observation, objects);
  result.timings.Add("predict", watch.ElapsedMs());
  if (!prediction.ok()) return prediction.status();
  result.prediction = std::move(prediction).value();
  // The fields' own points (predictor/replay) or the observation's.
  const Points3f& points = result.prediction.PointsOr(observation.points);
  if (result.prediction.num_points() != points.rows()) {
    return util::Internal("predictor '" + predictor_->key() + "' returned " +
                          std::to_string(result.prediction.num_points()) + " labels for " +
                          std::to_string(points.rows()) + " points");
  }

  const bool several = options_.instances.max > 1;
  bool split = false;      // result.votes already holds the split of the final labels
  double instances_ms = 0;  // both splits, when the mask filter needs one before it
  if (options_.mask_filter.enabled && result.prediction.has_center) {
    // The center votes use the pipeline's own voter (DFTr votes centers with WVWV, FFB6D with
    // MeanShift, each the voter of its pipeline); with several instances the candidates are the
    // instances' MeanShift modes, so the labels are split first (timed as "instances").
    std::map<int, double> radius_m;
    for (const auto& [obj_id, model] : objects) radius_m[obj_id] = model.radius;
    util::Result<MaskFilterResult> filtered = util::Internal("mask filter not run");
    if (several) {
      watch.Restart();
      result.votes = SplitVotes(result.prediction, points, objects);
      instances_ms = watch.ElapsedMs();
      watch.Restart();
      filtered = FilterMaskByCenters(result.prediction, points, radius_m, options_.mask_filter.radius_factor,
                                     std::span<const ObjectVotes>(result.votes));
    } else {
      watch.Restart();
      filtered = FilterMaskByCenters(result.prediction, points, radius_m, options_.mask_filter.radius_factor, *voter_);
    }
    if (!filtered.ok()) return filtered.status();
    // Labels the filter left as they were are split as they were.
    split = several && filtered->num_relabelled == 0;
    result.prediction.labels = std::move(filtered.value().labels);
    result.timings.Add("mask_filter", watch.ElapsedMs());
  }

  double vote_ms = 0, solve_ms = 0, refine_ms = 0;
  if (!split) {
    watch.Restart();
    result.votes = SplitVotes(result.prediction, points, objects);
    instances_ms += watch.ElapsedMs();
  }
  if (several) result.timings.Add("instances", instances_ms);
  result.poses = EstimatePoses(result.votes, objects, result.prediction.has_center, *voter_);
  for (const PoseEstimate& est : result.poses) {
    for (const auto& [stage, ms] : est.timings.stages_ms) {
      (stage == "vote" ? vote_ms : stage == "solve" ? solve_ms : refine_ms) += ms;
    }
  }
  result.timings.Add("vote", vote_ms);
  result.timings.Add("solve", solve_ms);
  if (refiner_) result.timings.Add("refine", refine_ms);
  return result;
}

util::Result<FrameResult> Pipeline::Run(const Frame& frame, const ObjectSet& objects) const {
  util::Stopwatch watch;
  auto observation = Preprocess(frame);
  const double preprocess_ms = watch.ElapsedMs();
  if (!observation.ok()) return observation.status();
  auto result = RunObservation(frame, observation.value(), objects);
  if (!result.ok()) return result.status();
  FrameResult out = std::move(result).value();
  out.timings.stages_ms.insert(out.timings.stages_ms.begin(), {"preprocess", preprocess_ms});
  return out;
}

}  // namespace posevote::pipeline
