#include "posevote/eval/evaluation.h"

#include <cmath>
#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <numeric>
#include <set>
#include <thread>
#include <tuple>

#include "posevote/util/parallel_for.h"
#include "common.h"
#include "posevote/eval/metrics.h"
#include "posevote/render/rasterizer.h"
#include "posevote/util/check.h"

namespace posevote::eval {
namespace {

using internal::kInf;
using internal::Mean;

using Matrix = std::vector<std::vector<double>>;  // [estimate][GT instance]

struct ObjectData {
  geometry::TriangleMesh mesh;  // metres; its vertices are the model points
  std::unique_ptr<AddSIndex> add_s_index;
  std::vector<geometry::Rigid3d> symmetries;
  double diameter_m = 0;
  bool symmetric = false;
};

// One (image, object) target with the errors of its kept estimates.
struct TargetData {
  int scene_id = 0, im_id = 0, obj_id = 0;
  std::vector<int> gt_ids;  // the GT instances of the object, in scene_gt.json order
  std::vector<bool> valid;
  std::vector<double> visib_fract;
  std::vector<double> scores;
  std::vector<std::size_t> result_ids;  // index in `results` of each kept estimate
  Matrix add_s, add_or_adds, ad_normalised, mssd_normalised, mspd_scaled, proj, keypoint;
  std::vector<Matrix> vsd;  // [τ]
};

struct ImageWork {
  int scene_id = 0, im_id = 0;
  std::map<int, int> inst_counts;  // obj_id → inst_count
  std::vector<TargetData> targets;
  util::Status status;
};

using ResultIndex = std::map<std::tuple<int, int, int>, std::vector<std::size_t>>;

Matrix Filled(std::size_t rows, std::size_t cols, double value) {
  return Matrix(rows, std::vector<double>(cols, value));
}

util::Status ScoreImage(const io::BopDataset& dataset, std::span<const io::BopResult> results,
                        const ResultIndex& result_index, const std::map<int, ObjectData>& objects,
                        const EvaluationOptions& options, ImageWork& work) {
  io::BopImageInfo info;
  cv::Mat depth;
  if (options.vsd) {
    io::BopFrameOptions frame_options;
    frame_options.rgb = false;
    auto frame = dataset.LoadFrame(work.scene_id, work.im_id, frame_options);
    if (!frame.ok()) return frame.status();
    info = frame.value().info;
    depth = frame.value().depth;
  } else {
    auto image = dataset.ImageInfo(work.scene_id, work.im_id);
    if (!image.ok()) return image.status();
    info = image.value();
  }
  if (!info.has_ground_truth) {
    return util::FailedPrecondition((dataset.ScenePath(work.scene_id) / "scene_gt.json").string() +
                                    ": missing, but image " + std::to_string(work.im_id) + " is a target");
  }
  const geometry::CameraIntrinsics& camera = info.camera;
  const double mspd_scale = BopMspdScale(camera.width);
  const std::size_t num_taus = options.vsd_options.taus.size();

  for (const auto& [obj_id, inst_count] : work.inst_counts) {
    const ObjectData& object = objects.at(obj_id);
    TargetData t;
    t.scene_id = work.scene_id;
    t.im_id = work.im_id;
    t.obj_id = obj_id;
    for (std::size_t g = 0; g < info.ground_truth.size(); ++g) {
      const io::BopGroundTruth& gt = info.ground_truth[g];
      if (gt.obj_id != obj_id) continue;
      t.gt_ids.push_back(static_cast<int>(g));
      t.visib_fract.push_back(gt.info ? gt.info->visib_fract : -1.0);
    }
    // Valid: the inst_count most visible instances (stable: ties keep scene_gt.json order).
    std::vector<std::size_t> by_visibility(t.gt_ids.size());
    std::iota(by_visibility.begin(), by_visibility.end(), 0);
    std::stable_sort(by_visibility.begin(), by_visibility.end(),
                     [&](std::size_t a, std::size_t b) { return t.visib_fract[a] > t.visib_fract[b]; });
    t.valid.assign(t.gt_ids.size(), false);
    for (std::size_t k = 0; k < by_visibility.size() && static_cast<int>(k) < inst_count; ++k) {
      t.valid[by_visibility[k]] = true;
    }
    // Kept estimates: the inst_count of highest score.
    std::vector<std::size_t> estimates;
    if (auto it = result_index.find({work.scene_id, work.im_id, obj_id}); it != result_index.end()) {
      estimates = it->second;
    }
    std::stable_sort(estimates.begin(), estimates.end(),
                     [&](std::size_t a, std::size_t b) { return results[a].score > results[b].score; });
    if (static_cast<int>(estimates.size()) > inst_count) estimates.resize(static_cast<std::size_t>(inst_count));

    const std::size_t ne = estimates.size(), ng = t.gt_ids.size();
    t.add_s = t.add_or_adds = t.ad_normalised = t.mssd_normalised = t.mspd_scaled = t.proj = t.keypoint =
        Filled(ne, ng, kInf);
    const auto fields = options.model_fields.find(obj_id);
    t.vsd.assign(num_taus, Filled(ne, ng, 1.0));
    std::vector<cv::Mat> gt_depth(ng);  // rendered on first use
    for (std::size_t e = 0; e < ne; ++e) {
      const io::BopResult& result = results[estimates[e]];
      t.scores.push_back(result.score);
      t.result_ids.push_back(estimates[e]);
      const geometry::Rigid3d& pose = result.cam_from_obj;
      const Points3d* voted = estimates[e] < options.result_keypoints.size() ? &options.result_keypoints[estimates[e]] : nullptr;
      cv::Mat est_depth;
      for (std::size_t g = 0; g < ng; ++g) {
        const geometry::Rigid3d& truth = info.ground_truth[static_cast<std::size_t>(t.gt_ids[g])].cam_from_obj;
        const Points3f& points = object.mesh.vertices;
        const double add = AddError(points, pose, truth);
        const double add_s = object.add_s_index->Error(pose, truth);
        const double add_or_adds = object.symmetric ? add_s : add;
        const bool spheres_overlap = SpheresOverlap(pose.translation, truth.translation, object.diameter_m);
        t.add_s[e][g] = add_s;
        t.add_or_adds[e][g] = add_or_adds;
        if (spheres_overlap) {
          t.ad_normalised[e][g] = add_or_adds / object.diameter_m;
          t.mssd_normalised[e][g] = MssdError(points, pose, truth, object.symmetries) / object.diameter_m;
        }
        t.mspd_scaled[e][g] = mspd_scale * MspdError(points, pose, truth, object.symmetries, camera);
        t.proj[e][g] = ProjError(points, pose, truth, camera);
        if (voted != nullptr && fields != options.model_fields.end() && voted->rows() == fields->second.rows() &&
            voted->rows() > 0) {
          // A symmetric object's keypoints are defined only up to its symmetries: the error is the
          // smallest over the ground truth composed with each of them, as MSSD takes its minimum.
          t.keypoint[e][g] =
              NearestSymmetricFields(*voted, truth, fields->second,
                                     object.symmetric ? std::span<const geometry::Rigid3d>(object.symmetries)
                                                      : std::span<const geometry::Rigid3d>())
                  .mean_error;
        }
        if (options.vsd && SphereProjectionsOverlap(pose.translation, truth.translation, 0.5 * object.diameter_m)) {
          if (est_depth.empty()) {
            auto rendered = render::RenderDepth(object.mesh, pose, camera);
            if (!rendered.ok()) return rendered.status();
            est_depth = rendered.value();
          }
          if (gt_depth[g].empty()) {
            auto rendered = render::RenderDepth(object.mesh, truth, camera);
            if (!rendered.ok()) return rendered.status();
            gt_depth[g] = rendered.value();
          }
          const std::vector<double> vsd =
              VsdFromDepth(depth, est_depth, gt_depth[g], camera, object.diameter_m, options.vsd_options);
          for (std::size_t k = 0; k < num_taus; ++k) t.vsd[k][e][g] = vsd[k];
        }
      }
    }
    work.targets.push_back(std::move(t));
  }
  return util::Status::Ok();
}

TargetErrors Errors(const TargetData& t, const Matrix& errors) {
  TargetErrors out;
  out.scene_id = t.scene_id;
  out.im_id = t.im_id;
  out.obj_id = t.obj_id;
  out.gt_valid = t.valid;
  out.scores = t.scores;
  out.errors = errors;
  return out;
}

}  // namespace

AccuracyCurve ComputeAccuracyCurve(std::span<const double> distances_m, double max_m, int steps) {
  PV_CHECK_MSG(steps > 0, "the accuracy curve needs at least one step");
  AccuracyCurve curve;
  for (int i = 0; i <= steps; ++i) {
    const double threshold = max_m * i / steps;
    curve.thresholds_m.push_back(threshold);
    curve.accuracy.push_back(AccuracyBelow(distances_m, threshold));
  }
  return curve;
}

util::Result<EvaluationReport> EvaluateBopResults(const io::BopDataset& dataset, std::span<const io::BopResult> results,
                                                  const EvaluationOptions& options) {
  EvaluationReport report;
  report.vsd_computed = options.vsd;
  report.results_read = static_cast<int>(results.size());

  // Targets by image.
  std::map<std::pair<int, int>, std::map<int, int>> targets;
  const std::filesystem::path targets_path = dataset.root() / options.targets_file;
  if (!options.targets_file.empty() && std::filesystem::exists(targets_path)) {
    auto loaded = dataset.LoadTargets(options.targets_file);
    if (!loaded.ok()) return loaded.status();
    report.targets_from_file = true;
    for (std::size_t i = 0; i < loaded.value().size(); ++i) {
      const io::BopTarget& target = loaded.value()[i];
      if (dataset.model_infos().count(target.obj_id) == 0) {
        return util::InvalidArgument(targets_path.string() + ": key \"[" + std::to_string(i) + "].obj_id\": object " +
                                     std::to_string(target.obj_id) + " is not in models_info.json");
      }
      targets[{target.scene_id, target.im_id}][target.obj_id] = target.inst_count;
    }
  } else {
    for (int scene_id : dataset.scene_ids()) {
      auto image_ids = dataset.ImageIds(scene_id);
      if (!image_ids.ok()) return image_ids.status();
      for (int im_id : image_ids.value()) {
        auto info = dataset.ImageInfo(scene_id, im_id);
        if (!info.ok()) return info.status();
        for (const io::BopGroundTruth& gt : info.value().ground_truth) ++targets[{scene_id, im_id}][gt.obj_id];
      }
    }
  }

  if (!options.images.empty()) {  // score only these images (a partial run)
    const std::set<std::pair<int, int>> keep(options.images.begin(), options.images.end());
    for (auto it = targets.begin(); it != targets.end();) it = keep.count(it->first) > 0 ? std::next(it) : targets.erase(it);
  }

  // Objects: meshes, symmetry sets, diameters.
  std::set<int> symmetric_ids(options.symmetric_obj_ids.begin(), options.symmetric_obj_ids.end());
  std::map<int, ObjectData> objects;
  for (const auto& [image, counts] : targets) {
    for (const auto& [obj_id, count] : counts) {
      if (objects.count(obj_id) > 0) continue;
      const auto info = dataset.model_infos().find(obj_id);
      if (info == dataset.model_infos().end()) {
        return util::InvalidArgument("object " + std::to_string(obj_id) + " of scene " + std::to_string(image.first) +
                                     " image " + std::to_string(image.second) + " is not in models_info.json");
      }
      auto mesh = dataset.LoadModel(obj_id);
      if (!mesh.ok()) return mesh.status();
      ObjectData& object = objects[obj_id];
      object.mesh.vertices = std::move(mesh.value().vertices);
      object.mesh.faces = std::move(mesh.value().faces);
      object.add_s_index = std::make_unique<AddSIndex>(object.mesh.vertices);
      object.symmetries = SymmetryTransformations(info->second, options.max_sym_disc_step);
      object.diameter_m = info->second.diameter_m;
      object.symmetric = options.symmetric_obj_ids.empty() ? info->second.symmetric() : symmetric_ids.count(obj_id) > 0;
      if (!(object.diameter_m > 0)) {
        return util::InvalidArgument(dataset.ModelPath(obj_id).parent_path().string() + "/models_info.json: object " +
                                     std::to_string(obj_id) + ": diameter must be positive");
      }
    }
  }
  for (const auto& [obj_id, object] : objects) {
    if (object.symmetric) report.symmetric_obj_ids.push_back(obj_id);
  }

  ResultIndex result_index;
  for (std::size_t i = 0; i < results.size(); ++i) {
    result_index[{results[i].scene_id, results[i].im_id, results[i].obj_id}].push_back(i);
  }

  std::vector<ImageWork> images;
  for (const auto& [image, counts] : targets) {
    ImageWork work;
    work.scene_id = image.first;
    work.im_id = image.second;
    work.inst_counts = counts;
    images.push_back(std::move(work));
  }
  const int threads = options.num_threads > 0 ? options.num_threads
                                              : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  util::ParallelFor(static_cast<int>(images.size()), 1, threads, [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      ImageWork& work = images[static_cast<std::size_t>(i)];
      work.status = ScoreImage(dataset, results, result_index, objects, options, work);
    }
  });
  for (const ImageWork& work : images) {
    if (!work.status.ok()) return work.status;
  }

  // Per error function, the target lists in image order.
  const std::size_t num_taus = options.vsd_options.taus.size();
  std::vector<TargetErrors> add_s, add_or_adds, ad, mssd, mspd, proj;
  std::vector<std::vector<TargetErrors>> vsd(num_taus);
  for (const ImageWork& work : images) {
    for (const TargetData& t : work.targets) {
      add_s.push_back(Errors(t, t.add_s));
      add_or_adds.push_back(Errors(t, t.add_or_adds));
      ad.push_back(Errors(t, t.ad_normalised));
      mssd.push_back(Errors(t, t.mssd_normalised));
      mspd.push_back(Errors(t, t.mspd_scaled));
      proj.push_back(Errors(t, t.proj));
      for (std::size_t k = 0; k < num_taus; ++k) vsd[k].push_back(Errors(t, t.vsd[k]));
      report.results_scored += static_cast<int>(t.scores.size());
      ++report.targets;
    }
  }
  report.images = static_cast<int>(images.size());
  report.results_unused = report.results_read - report.results_scored;

  // Per valid GT instance: the ADD-type distance of the estimate assigned on that distance.
  std::map<int, std::vector<double>> object_add_s, object_add_or_adds, object_keypoint;
  std::vector<double> all_keypoint;
  std::vector<double> all_add_s, all_add_or_adds;
  std::map<int, int> object_estimates;
  std::size_t i = 0;  // index of the target in the lists above
  for (const ImageWork& work : images) {
    for (const TargetData& t : work.targets) {
      const std::vector<int> match_s = MatchPoses(add_s[i], kInf);
      const std::vector<int> match_or = MatchPoses(add_or_adds[i], kInf);
      const std::vector<int> match_ad = MatchPoses(ad[i], 0.1);
      const std::vector<int> match_proj = MatchPoses(proj[i], options.proj_threshold_px);
      const std::vector<int> match_proj_any = MatchPoses(proj[i], kInf);
      ++i;
      object_estimates[t.obj_id] += static_cast<int>(t.scores.size());
      for (std::size_t g = 0; g < t.gt_ids.size(); ++g) {
        if (!t.valid[g]) continue;
        InstanceScore s;
        s.scene_id = t.scene_id;
        s.im_id = t.im_id;
        s.obj_id = t.obj_id;
        s.gt_id = t.gt_ids[g];
        s.visib_fract = t.visib_fract[g];
        s.add_s_m = match_s[g] >= 0 ? t.add_s[static_cast<std::size_t>(match_s[g])][g] : kInf;
        s.add_or_adds_m = match_or[g] >= 0 ? t.add_or_adds[static_cast<std::size_t>(match_or[g])][g] : kInf;
        s.add_or_adds_correct = match_ad[g] >= 0;
        s.add_or_adds_result = match_ad[g] >= 0 ? static_cast<int>(t.result_ids[static_cast<std::size_t>(match_ad[g])]) : -1;
        s.proj_px = match_proj_any[g] >= 0 ? t.proj[static_cast<std::size_t>(match_proj_any[g])][g] : kInf;
        s.proj_correct = match_proj[g] >= 0;
        s.keypoint_error_m = match_s[g] >= 0 ? t.keypoint[static_cast<std::size_t>(match_s[g])][g] : kInf;
        if (std::isfinite(s.keypoint_error_m)) {
          object_keypoint[t.obj_id].push_back(s.keypoint_error_m);
          all_keypoint.push_back(s.keypoint_error_m);
        }
        report.instance_scores.push_back(s);
        object_add_s[t.obj_id].push_back(s.add_s_m);
        object_add_or_adds[t.obj_id].push_back(s.add_or_adds_m);
        all_add_s.push_back(s.add_s_m);
        all_add_or_adds.push_back(s.add_or_adds_m);
      }
    }
  }
  report.instances = static_cast<int>(report.instance_scores.size());

  report.bop = ComputeBopScores(vsd, mssd, mspd);
  const RecallCounts ad_counts = CountMatches(ad, 0.1);
  report.add_or_adds_accuracy = ad_counts.total.recall();
  const RecallCounts proj_counts = CountMatches(proj, options.proj_threshold_px);
  report.proj_accuracy = proj_counts.total.recall();
  report.keypoint_error_mean_m = Mean(all_keypoint);
  report.keypoint_instances = static_cast<int>(all_keypoint.size());
  report.add_s_auc_all = YcbVideoAuc(all_add_s, options.auc_max_threshold_m);
  report.add_or_adds_auc_all = YcbVideoAuc(all_add_or_adds, options.auc_max_threshold_m);

  std::vector<double> auc_s, auc_or;
  for (const auto& [obj_id, object] : objects) {
    ObjectEvaluation o;
    o.obj_id = obj_id;
    o.symmetric = object.symmetric;
    o.diameter_m = object.diameter_m;
    o.estimates = object_estimates[obj_id];
    const auto count = ad_counts.per_object.find(obj_id);
    o.instances = count == ad_counts.per_object.end() ? 0 : count->second.targets;
    o.add_or_adds_accuracy = count == ad_counts.per_object.end() ? 0 : count->second.recall();
    const auto proj_count = proj_counts.per_object.find(obj_id);
    o.proj_accuracy = proj_count == proj_counts.per_object.end() ? 0 : proj_count->second.recall();
    o.keypoint_error_mean_m = Mean(object_keypoint[obj_id]);
    o.keypoint_instances = static_cast<int>(object_keypoint[obj_id].size());
    o.add_s_auc = YcbVideoAuc(object_add_s[obj_id], options.auc_max_threshold_m);
    o.add_or_adds_auc = YcbVideoAuc(object_add_or_adds[obj_id], options.auc_max_threshold_m);
    if (const auto it = report.bop.per_object.find(obj_id); it != report.bop.per_object.end()) {
      o.ar_vsd = it->second.ar_vsd;
      o.ar_mssd = it->second.ar_mssd;
      o.ar_mspd = it->second.ar_mspd;
      o.ar = it->second.ar;
    }
    if (o.instances > 0) {
      auc_s.push_back(o.add_s_auc);
      auc_or.push_back(o.add_or_adds_auc);
    }
    report.objects.push_back(o);
  }
  report.add_s_auc_average = Mean(auc_s);
  report.add_or_adds_auc_average = Mean(auc_or);
  return report;
}

}  // namespace posevote::eval
