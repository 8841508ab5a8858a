#include "posevote/pipeline/mask_filter.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <utility>

namespace posevote::pipeline {

namespace {

// The center-field votes of the points labelled `obj_id`.
VoteInput CenterVotes(const FieldPrediction& prediction, const Points3f& points, int obj_id) {
  const int center = prediction.num_keypoints;
  std::vector<int> rows;
  for (int i = 0; i < prediction.num_points(); ++i) {
    if (prediction.labels[i] == obj_id) rows.push_back(i);
  }
  const int m = static_cast<int>(rows.size());
  VoteInput votes;
  votes.obj_id = obj_id;
  votes.offsets_have_magnitude = prediction.offsets_have_magnitude;
  votes.points.resize(m, 3);
  Points3f offsets(m, 3);
  for (int j = 0; j < m; ++j) {
    votes.points.row(j) = points.row(rows[j]);
    offsets.row(j) = prediction.offsets[center].row(rows[j]);
  }
  votes.offsets.push_back(std::move(offsets));
  if (!prediction.confidences.empty()) {
    Eigen::VectorXf weights(m);
    for (int j = 0; j < m; ++j) weights[j] = prediction.confidences[center][rows[j]];
    votes.weights.push_back(std::move(weights));
  }
  return votes;
}

util::Status CheckInputs(const FieldPrediction& prediction, const Points3f& points, double radius_factor) {
  const int n = prediction.num_points();
  if (points.rows() != n) {
    return util::InvalidArgument("mask filter: " + std::to_string(points.rows()) + " points for " + std::to_string(n) +
                                 " labels");
  }
  if (!prediction.has_center) return util::InvalidArgument("mask filter: the prediction has no center field");
  if (static_cast<int>(prediction.offsets.size()) != prediction.num_fields()) {
    return util::InvalidArgument("mask filter: " + std::to_string(prediction.offsets.size()) + " offset fields for " +
                                 std::to_string(prediction.num_fields()) + " fields");
  }
  if (prediction.offsets[prediction.num_keypoints].rows() != n) {
    return util::InvalidArgument("mask filter: the center offsets have " +
                                 std::to_string(prediction.offsets[prediction.num_keypoints].rows()) + " rows for " +
                                 std::to_string(n) + " points");
  }
  if (!prediction.confidences.empty() && (static_cast<int>(prediction.confidences.size()) != prediction.num_fields() ||
                                          prediction.confidences[prediction.num_keypoints].size() != n)) {
    return util::InvalidArgument("mask filter: the confidences do not match the fields and points");
  }
  if (!prediction.offsets_have_magnitude) {
    return util::FailedPrecondition(
        "mask filter: the offsets carry only directions, but the predicted centers p - o need their magnitude");
  }
  if (!(radius_factor > 0.0) || !std::isfinite(radius_factor)) {
    return util::InvalidArgument("mask filter: radius_factor must be positive");
  }
  return util::Status::Ok();
}

}  // namespace

namespace {

// Steps shared by both filters: the classes' limits (radius_factor · radius), the classes without
// a model made background, then (Relabel) every foreground point given its nearest candidate.
struct Filter {
  std::map<int, double> limits;  // class → radius_factor · radius, for the classes present
  MaskFilterResult result;
};

util::Result<Filter> Prepare(const FieldPrediction& prediction, const Points3f& points,
                             const std::map<int, double>& radius_m, double radius_factor) {
  PV_RETURN_IF_ERROR(CheckInputs(prediction, points, radius_factor));
  Filter filter;
  std::set<int> unknown;  // labelled classes without an object model
  for (int label : prediction.labels) {
    if (label <= 0 || filter.limits.count(label) > 0 || unknown.count(label) > 0) continue;
    const auto radius = radius_m.find(label);
    if (radius == radius_m.end()) {
      unknown.insert(label);
      continue;
    }
    if (!(radius->second > 0.0) || !std::isfinite(radius->second)) {
      return util::InvalidArgument("mask filter: no positive radius for object " + std::to_string(label));
    }
    filter.limits[label] = radius_factor * radius->second;
  }
  MaskFilterResult& result = filter.result;
  result.labels = prediction.labels;
  // A class the scene has no model for cannot be posed: its points become background, and the
  // class is reported as skipped (a network trained on more objects than the dataset has).
  for (int label : unknown) {
    result.skipped[label] = util::NotFound("mask filter: no object model for predicted class " + std::to_string(label));
  }
  for (int& label : result.labels) {
    if (unknown.count(label) > 0) {
      label = 0;
      ++result.num_relabelled;
    }
  }
  return filter;
}

// Relabels by result.candidates (sorted by class id: ties go to the lower one).
MaskFilterResult Relabel(const FieldPrediction& prediction, const Points3f& points, Filter filter) {
  MaskFilterResult& result = filter.result;
  if (result.candidates.empty()) return std::move(result);
  const Points3f& center_offsets = prediction.offsets[prediction.num_keypoints];
  for (int i = 0; i < prediction.num_points(); ++i) {
    if (result.labels[i] <= 0) continue;  // background, or a class without a model (above)
    const Eigen::Vector3d q =
        points.row(i).transpose().cast<double>() - center_offsets.row(i).transpose().cast<double>();
    if (!q.allFinite()) continue;
    int nearest = 0;
    double nearest_distance = std::numeric_limits<double>::infinity();
    for (const auto& [obj_id, center] : result.candidates) {
      const double distance = (q - center).norm();
      if (distance < nearest_distance) {
        nearest_distance = distance;
        nearest = obj_id;
      }
    }
    if (nearest_distance < filter.limits.at(nearest) && result.labels[i] != nearest) {
      result.labels[i] = nearest;
      ++result.num_relabelled;
    }
  }
  return std::move(result);
}

}  // namespace

util::Result<MaskFilterResult> FilterMaskByCenters(const FieldPrediction& prediction, const Points3f& points,
                                                   const std::map<int, double>& radius_m, double radius_factor,
                                                   const Voter& center_voter) {
  auto filter = Prepare(prediction, points, radius_m, radius_factor);
  if (!filter.ok()) return filter.status();
  MaskFilterResult& result = filter->result;
  for (const auto& [obj_id, limit] : filter->limits) {
    auto voted = center_voter.Vote(CenterVotes(prediction, points, obj_id));
    if (!voted.ok()) {
      result.skipped[obj_id] = voted.status();
      continue;
    }
    if (!voted->field_status.empty() && !voted->field_status[0].ok()) {
      result.skipped[obj_id] = voted->field_status[0];
      continue;
    }
    const Eigen::Vector3d center = voted->positions.row(0).transpose();
    result.centers[obj_id] = center;
    result.candidates.emplace_back(obj_id, center);  // std::map order: by class id
  }
  return Relabel(prediction, points, std::move(filter).value());
}

util::Result<MaskFilterResult> FilterMaskByCenters(const FieldPrediction& prediction, const Points3f& points,
                                                   const std::map<int, double>& radius_m, double radius_factor,
                                                   std::span<const ObjectVotes> instances) {
  auto filter = Prepare(prediction, points, radius_m, radius_factor);
  if (!filter.ok()) return filter.status();
  MaskFilterResult& result = filter->result;
  for (const ObjectVotes& instance : instances) {
    const int obj_id = instance.votes.obj_id;
    if (filter->limits.count(obj_id) > 0 && instance.center.allFinite()) {
      result.candidates.emplace_back(obj_id, instance.center);
    }
  }
  std::stable_sort(result.candidates.begin(), result.candidates.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [obj_id, limit] : filter->limits) {
    const bool found = std::any_of(result.candidates.begin(), result.candidates.end(),
                                   [id = obj_id](const auto& c) { return c.first == id; });
    if (!found) result.skipped[obj_id] = util::NotFound("mask filter: no instance center for object " + std::to_string(obj_id));
  }
  return Relabel(prediction, points, std::move(filter).value());
}

}  // namespace posevote::pipeline
