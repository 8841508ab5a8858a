// Synthetic scenes with known truth for the solver tests and benchmarks: random poses,
// keypoints, box and L-shaped meshes, and surface samples seen from the camera.
// Frames: models in the object frame, observations in the camera frame (x_cam = R x_obj + t,
// the camera looks along +z). Units: metres and radians. Every function takes its random
// generator, so callers seed them (the header holds no state).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/pipeline/types.h"

namespace posevote::solvers::testing {

inline constexpr double kDegree = M_PI / 180.0;

inline Eigen::Vector3d RandomUnitVector(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = {normal(rng), normal(rng), normal(rng)};
  } while (v.norm() < 1e-6);
  return v.normalized();
}

// A rotation uniform on SO(3) (normalised Gaussian quaternion).
inline Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  return q.normalized().toRotationMatrix();
}

// An object 0.5–0.9 m in front of the camera, in any orientation.
inline geometry::Rigid3d RandomPose(std::mt19937& rng) {
  std::uniform_real_distribution<double> lateral(-0.15, 0.15), depth(0.5, 0.9);
  return {RandomRotation(rng), Eigen::Vector3d(lateral(rng), lateral(rng), depth(rng))};
}

// An object 0.5–0.9 m in front of the camera, seen from the object-frame direction
// (±1, ±0.8, ±1.2) (random signs) with a random roll about it: three faces of a box are in
// view, each at least a fifth of the visible area.
inline geometry::Rigid3d ObliquePose(std::mt19937& rng) {
  geometry::Rigid3d pose = RandomPose(rng);
  std::bernoulli_distribution flip(0.5);
  std::uniform_real_distribution<double> roll(-M_PI, M_PI);
  const Eigen::Vector3d to_camera_in_object =
      Eigen::Vector3d(flip(rng) ? 1 : -1, flip(rng) ? 0.8 : -0.8, flip(rng) ? 1.2 : -1.2).normalized();
  const Eigen::Vector3d to_camera_in_camera = -pose.translation.normalized();
  pose.rotation = (Eigen::Quaterniond::FromTwoVectors(to_camera_in_object, to_camera_in_camera) *
                   Eigen::AngleAxisd(roll(rng), to_camera_in_object))
                      .toRotationMatrix();
  return pose;
}

// `pose` moved by a rotation of exactly `angle_rad` about a random axis and a translation of
// exactly `offset_m` in a random direction (applied in the camera frame).
inline geometry::Rigid3d Perturb(const geometry::Rigid3d& pose, double angle_rad, double offset_m, std::mt19937& rng) {
  const geometry::Rigid3d delta{Eigen::AngleAxisd(angle_rad, RandomUnitVector(rng)).toRotationMatrix(),
                                offset_m * RandomUnitVector(rng)};
  return delta * pose;
}

// Rotation error (rad) and translation error (m) between two poses.
inline double RotationError(const geometry::Rigid3d& a, const geometry::Rigid3d& b) {
  return Eigen::AngleAxisd(a.rotation.transpose() * b.rotation).angle();
}
inline double TranslationError(const geometry::Rigid3d& a, const geometry::Rigid3d& b) {
  return (a.translation - b.translation).norm();
}

// `count` points uniform in the box [-half, half] (object frame).
inline Points3d RandomPoints(int count, const Eigen::Vector3d& half, std::mt19937& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  Points3d points(count, 3);
  for (int i = 0; i < count; ++i) points.row(i) << unit(rng) * half.x(), unit(rng) * half.y(), unit(rng) * half.z();
  return points;
}

// Appends the six faces of the axis-aligned box [lo, hi] as separate plates: on each face a
// grid of vertices at the centres of square-ish cells of about `cell_m`, joined by triangles
// wound outward. Each plate has its own vertices, so normals from faces are exactly the face
// normals, and no vertex lies on an edge: a point sampled on a plate is nearer to a vertex of
// its own plate (within half a cell diagonal) than to one of a neighbouring plate (at least
// half a cell off the edge on each side), so nearest-vertex matching picks the right face.
inline void AppendBox(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, float cell_m,
                      std::vector<Eigen::Vector3f>& vertices, std::vector<Eigen::Vector3i>& faces) {
  Eigen::Vector3i cells;
  for (int k = 0; k < 3; ++k) cells(k) = std::max(2, static_cast<int>(std::lround((hi(k) - lo(k)) / cell_m)));
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      // (u, v, axis) is right-handed for the + side; the - side swaps u and v to face outward.
      int u = (axis + 1) % 3, v = (axis + 2) % 3;
      if (side == 0) std::swap(u, v);
      const int first = static_cast<int>(vertices.size());
      for (int i = 0; i < cells(u); ++i) {
        for (int j = 0; j < cells(v); ++j) {
          Eigen::Vector3f x;
          x(axis) = side == 0 ? lo(axis) : hi(axis);
          x(u) = lo(u) + (hi(u) - lo(u)) * (static_cast<float>(i) + 0.5f) / static_cast<float>(cells(u));
          x(v) = lo(v) + (hi(v) - lo(v)) * (static_cast<float>(j) + 0.5f) / static_cast<float>(cells(v));
          vertices.push_back(x);
        }
      }
      auto index = [&](int i, int j) { return first + i * cells(v) + j; };
      for (int i = 0; i + 1 < cells(u); ++i) {
        for (int j = 0; j + 1 < cells(v); ++j) {
          faces.emplace_back(index(i, j), index(i + 1, j), index(i + 1, j + 1));
          faces.emplace_back(index(i, j), index(i + 1, j + 1), index(i, j + 1));
        }
      }
    }
  }
}

inline pipeline::ObjectModel MeshModel(const std::vector<Eigen::Vector3f>& vertices,
                                       const std::vector<Eigen::Vector3i>& faces, std::mt19937& rng) {
  pipeline::ObjectModel model;
  model.obj_id = 1;
  model.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (std::size_t i = 0; i < vertices.size(); ++i)
    model.vertices.row(static_cast<Eigen::Index>(i)) = vertices[i].transpose();
  model.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t i = 0; i < faces.size(); ++i) model.faces.row(static_cast<Eigen::Index>(i)) = faces[i].transpose();
  const Eigen::Vector3f lo = model.vertices.colwise().minCoeff(), hi = model.vertices.colwise().maxCoeff();
  model.center = (0.5f * (lo + hi)).cast<double>();
  model.keypoints = RandomPoints(8, (0.5f * (hi - lo)).cast<double>(), rng).rowwise() + model.center.transpose();
  return model;
}

// A 0.12 × 0.08 × 0.05 m box centred on the origin, cells of about `cell_m`.
inline pipeline::ObjectModel BoxModel(float cell_m, std::mt19937& rng) {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> faces;
  AppendBox({-0.06f, -0.04f, -0.025f}, {0.06f, 0.04f, 0.025f}, cell_m, vertices, faces);
  return MeshModel(vertices, faces, rng);
}

// An L-shaped object without symmetries: a 0.12 × 0.03 × 0.04 m bar and a 0.03 × 0.09 × 0.04 m
// bar meeting at one end, plus a 0.03 × 0.03 × 0.02 m block on top of the corner.
inline pipeline::ObjectModel LShapeModel(float cell_m, std::mt19937& rng) {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> faces;
  AppendBox({-0.06f, -0.045f, -0.02f}, {0.06f, -0.015f, 0.02f}, cell_m, vertices, faces);
  AppendBox({-0.06f, -0.015f, -0.02f}, {-0.03f, 0.045f, 0.02f}, cell_m, vertices, faces);
  AppendBox({-0.06f, -0.045f, 0.02f}, {-0.03f, -0.015f, 0.04f}, cell_m, vertices, faces);
  return MeshModel(vertices, faces, rng);
}

// `count` points sampled uniformly by area on the triangles of `model` posed by
// `cam_from_obj`, returned in the camera frame. With `visible_only`, only on the triangles
// that face the camera (back-face culling: exact visibility for a convex model). Empty when
// no triangle qualifies (e.g. the camera inside the model).
inline Points3f SampleSurface(const pipeline::ObjectModel& model, const geometry::Rigid3d& cam_from_obj, int count,
                              bool visible_only, std::mt19937& rng) {
  std::vector<int> visible;
  std::vector<double> areas;
  for (Eigen::Index f = 0; f < model.faces.rows(); ++f) {
    const Eigen::Vector3d a = cam_from_obj * model.vertices.row(model.faces(f, 0)).transpose().cast<double>();
    const Eigen::Vector3d b = cam_from_obj * model.vertices.row(model.faces(f, 1)).transpose().cast<double>();
    const Eigen::Vector3d c = cam_from_obj * model.vertices.row(model.faces(f, 2)).transpose().cast<double>();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (visible_only && n.dot(a) >= 0) continue;  // faces away from the camera at the origin
    visible.push_back(static_cast<int>(f));
    areas.push_back(0.5 * n.norm());
  }
  if (visible.empty()) return Points3f(0, 3);
  std::discrete_distribution<int> pick(areas.begin(), areas.end());
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Points3f points(count, 3);
  for (int i = 0; i < count; ++i) {
    const int f = visible[static_cast<std::size_t>(pick(rng))];
    double r1 = unit(rng), r2 = unit(rng);
    if (r1 + r2 > 1) {
      r1 = 1 - r1;
      r2 = 1 - r2;
    }
    const Eigen::Vector3d a = model.vertices.row(model.faces(f, 0)).transpose().cast<double>();
    const Eigen::Vector3d b = model.vertices.row(model.faces(f, 1)).transpose().cast<double>();
    const Eigen::Vector3d c = model.vertices.row(model.faces(f, 2)).transpose().cast<double>();
    points.row(i) = (cam_from_obj * (a + r1 * (b - a) + r2 * (c - a))).transpose().cast<float>();
  }
  return points;
}

// Exact voted keypoints: the model's fields posed by `cam_from_obj`, all OK.
inline pipeline::Keypoints ExactKeypoints(const Points3d& model_points, const geometry::Rigid3d& cam_from_obj) {
  pipeline::Keypoints keypoints;
  keypoints.positions = cam_from_obj.Apply(model_points);
  keypoints.field_status.assign(static_cast<std::size_t>(model_points.rows()), util::Status::Ok());
  return keypoints;
}

// Adds isotropic Gaussian noise of standard deviation sigma_m to every keypoint.
inline void AddNoise(pipeline::Keypoints& keypoints, double sigma_m, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, sigma_m);
  for (Eigen::Index i = 0; i < keypoints.positions.rows(); ++i) {
    keypoints.positions.row(i) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
  }
}

// A box (BoxModel) in front of the camera with its fields (keypoints + center), exact voted
// keypoints, and visible surface points as the object's votes.
struct BoxScene {
  pipeline::ObjectModel model;
  Points3d fields;
  geometry::Rigid3d truth;
  pipeline::Keypoints keypoints;
  pipeline::VoteInput votes;
};

// The BoxScene of a box with cells of about `cell_m` and `num_keypoints` random keypoints
// inside it, seen from a random (or, with `oblique`, a three-faces-in-view) pose, with
// `num_points` visible surface points.
inline BoxScene MakeBoxScene(float cell_m, int num_keypoints, bool oblique, int num_points, std::mt19937& rng) {
  BoxScene s;
  s.model = BoxModel(cell_m, rng);
  if (num_keypoints != s.model.keypoints.rows()) {
    s.model.keypoints = RandomPoints(num_keypoints, {0.06, 0.04, 0.025}, rng).rowwise() + s.model.center.transpose();
  }
  s.fields = s.model.FieldPoints(true);
  s.truth = oblique ? ObliquePose(rng) : RandomPose(rng);
  s.keypoints = ExactKeypoints(s.fields, s.truth);
  s.votes.obj_id = s.model.obj_id;
  s.votes.points = SampleSurface(s.model, s.truth, num_points, /*visible_only=*/true, rng);
  return s;
}

}  // namespace posevote::solvers::testing
