// The data types of the pipeline's data path (docs/architecture.md §1):
//   Frame → Observation → FieldPrediction → VoteInput (per object) → Keypoints → PoseEstimate
//
// Conventions (all types):
//   - units are metres and radians; millimetres appear only at the BOP file boundary;
//   - transforms are named target_from_source: x_cam = cam_from_obj * x_obj;
//   - offsets follow the reference code: offset = point − keypoint (metres); a direction is a
//     unit offset;
//   - object ids are BOP ids (≥ 1); label 0 is background.
// These are plain value types: copyable, no shared state, safe to use from one thread each.
#pragma once

#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "posevote/geometry/pyramid.h"
#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::pipeline {

// Ground truth of one object instance in a frame (synthetic scenes and datasets).
struct ObjectGroundTruth {
  int obj_id = 0;
  geometry::Rigid3d cam_from_obj;
};

// One RGB-D frame as it comes from a camera or a dataset.
struct Frame {
  cv::Mat rgb;                         // CV_8UC3, RGB order, height × width
  cv::Mat depth;                       // CV_32FC1, metres, 0 = invalid
  geometry::CameraIntrinsics camera;
  std::string frame_id;
  // Optional: present for synthetic scenes and annotated datasets (used by the oracle
  // predictor and by evaluation, never by a learned predictor).
  std::vector<ObjectGroundTruth> ground_truth;
  cv::Mat label_map;                   // CV_32SC1 object id per pixel (0 = background), may be empty
  // CV_32SC1 per pixel 1 + the index in ground_truth of the instance seen there (0 = none), may
  // be empty: what tells two instances of one object apart (a dataset's per-instance masks).
  cv::Mat instance_map;
  // Where a dataset frame comes from (SplitSource::LoadFrame sets them for a BOP split; empty and
  // -1 for other frames): the scene folder ROOT/SPLIT/SCENE and the BOP ids. predictor/replay
  // finds its files by them.
  std::filesystem::path scene_dir;
  int scene_id = -1, im_id = -1;
};

// Index structures over the sampled points, for the point backbone: per level the kNN, pooling
// and up-sampling indices, plus [FFB6D]'s fusion indices when requested (see geometry/pyramid.h).
using PointPyramid = geometry::PointPyramid;

// The preprocessed frame: what a predictor consumes.
struct Observation {
  cv::Mat xyz_map;                 // CV_32FC3, camera frame, metres; 0 where depth is invalid
  Points3f points;                 // N × 3 sampled points, camera frame, metres
  Points3f normals;                // N × 3 unit normals, (0, 0, 0) where there is none; empty with normals: none
  cv::Mat normal_map;              // CV_32FC3 per-pixel normals the rows of `normals` come from (may be empty)
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> colors;  // N × 3, RGB 0–255
  Eigen::VectorXi pixel_index;     // N: row * width + column of each point
  PointPyramid pyramid;
  std::vector<int> gt_labels;      // N: ground-truth object id per point when the frame has a label map
  std::vector<int> gt_instances;   // N: Frame::instance_map per point when the frame has one (else empty)
  int width = 0, height = 0;
};

// What a predictor writes: per point a label and, for each of K keypoints and (optionally) the
// center, an offset and a confidence. Field f ∈ [0, K) is keypoint f; field K is the center
// when has_center.
struct FieldPrediction {
  int num_keypoints = 0;           // K, not counting the center
  bool has_center = true;
  bool offsets_have_magnitude = true;  // false: only the directions are meaningful
  std::vector<int> labels;         // N: object id per point (0 = background)
  std::vector<float> label_scores; // N: probability of the chosen label (may be empty)
  std::vector<Points3f> offsets;   // num_fields() of N × 3, offset = point − keypoint (m)
  std::vector<Eigen::VectorXf> confidences;  // num_fields() of N, in (0, 1]; empty = all 1
  // N × 3 camera-frame points the fields belong to, when they are not Observation::points
  // (predictor/replay: the points the network saw); the pipeline then votes with these. Empty:
  // the observation's.
  Points3f points;
  bool has_points() const { return points.rows() > 0; }
  const Points3f& PointsOr(const Points3f& observed) const { return has_points() ? points : observed; }
  int num_fields() const { return num_keypoints + (has_center ? 1 : 0); }
  int num_points() const { return static_cast<int>(labels.size()); }
};

// Votes held by someone else (the Python binding: numpy's memory, read without a copy), packed
// float rows: point i is points[3 i], [3 i + 1], [3 i + 2], likewise each field's offsets; the
// weights are one float per point.
struct VoteView {
  std::span<const float> points;                // 3 M
  std::vector<std::span<const float>> offsets;  // F of 3 M
  std::vector<std::span<const float>> weights;  // F of M; empty = all 1
};

// The votes of one object instance: the input of a voter. They are either owned (the matrices)
// or, when view.points is not empty, viewed (the matrices stay empty and the viewed memory must
// outlive every use of the VoteInput). Readers use the accessors below, which serve both.
struct VoteInput {
  int obj_id = 0;
  Points3f points;                 // M × 3 camera-frame points of the object
  std::vector<Points3f> offsets;   // F of M × 3, offset = point − keypoint (m)
  std::vector<Eigen::VectorXf> weights;  // F of M confidences in [0, 1]; empty = all 1
  bool offsets_have_magnitude = true;
  VoteView view;
  bool is_view() const { return !view.points.empty(); }
  int num_fields() const { return static_cast<int>(is_view() ? view.offsets.size() : offsets.size()); }
  int num_points() const { return static_cast<int>(is_view() ? view.points.size() / 3 : points.rows()); }
  bool has_weights() const { return is_view() ? !view.weights.empty() : !weights.empty(); }
  // Packed rows (see VoteView); field_weights is nullptr without weights.
  const float* points_data() const { return is_view() ? view.points.data() : points.data(); }
  const float* field_offsets(int f) const { return is_view() ? view.offsets[f].data() : offsets[f].data(); }
  const float* field_weights(int f) const {
    if (!has_weights()) return nullptr;
    return is_view() ? view.weights[f].data() : weights[f].data();
  }
  Eigen::Map<const Points3f> PointsMatrix() const { return {points_data(), num_points(), 3}; }
};

// What a voter writes: one 3-D position per field, in the camera frame.
struct Keypoints {
  Points3d positions;              // F × 3, metres
  std::vector<Eigen::Matrix3d> covariances;  // F (may be empty when the voter has none), m²
  std::vector<double> spread_m;    // F: weighted RMS residual of the votes (m)
  std::vector<int> inlier_counts;  // F: votes that supported the winner
  std::vector<double> condition;   // F: condition number of the normal matrix, if the voter has one
  // Per field: OK, or why that keypoint is unreliable (kDegenerate: parallel lines, ...).
  std::vector<util::Status> field_status;
};

// Wall time of each stage, milliseconds, in execution order.
struct StageTimings {
  std::vector<std::pair<std::string, double>> stages_ms;
  void Add(std::string stage, double ms) { stages_ms.emplace_back(std::move(stage), ms); }
  double Total() const {
    double total = 0;
    for (const auto& s : stages_ms) total += s.second;
    return total;
  }
};

// The final pose of one object.
struct PoseEstimate {
  int obj_id = 0;
  geometry::Rigid3d cam_from_obj;
  double score = 0;                // in [0, 1], higher is better
  Keypoints keypoints;             // the voted keypoints the pose was fit to
  StageTimings timings;            // vote, solve, refine
  util::Status status;             // not OK: no pose should be used
};

// What posevote knows about an object: its model points and keypoints (object frame).
struct ObjectModel {
  int obj_id = 0;
  std::string name;
  Points3f vertices;               // model surface points (object frame, metres)
  Points3f normals;                // V × 3 unit vertex normals (object frame); may be empty
  Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> faces;  // triangles (may be empty)
  Points3d keypoints;              // K × 3 keypoints (object frame, metres), without the center
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // bounding-box center (object frame)
  double diameter = 0;             // largest vertex-to-vertex distance (m)
  double radius = 0;               // largest distance from the center to a vertex (m)
  bool symmetric = false;          // evaluated with ADD-S
  // Object-frame transformations that leave the model unchanged, the identity first
  // (models_info.json's discrete ones, the continuous ones discretised as
  // eval::SymmetryTransformations does); empty when none are known.
  std::vector<geometry::Rigid3d> symmetries;
  // The fields a pipeline fits to: the keypoints, then the center (F × 3).
  Points3d FieldPoints(bool with_center) const;
};

// The objects of a scene or dataset, by id.
using ObjectSet = std::map<int, ObjectModel>;

}  // namespace posevote::pipeline
