#include "posevote/synth/scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

#include "posevote/geometry/keypoints.h"
#include "posevote/geometry/mesh.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

namespace posevote::synth {

using pipeline::Frame;
using pipeline::ObjectModel;
using pipeline::ObjectSet;

namespace {

constexpr int kNumShapes = 4;
constexpr double kCycleScale = 0.85;
// Off-axis spheres project to ellipses somewhat larger than the on-axis disc.
constexpr double kDiscMargin = 1.1;

geometry::TriangleMesh MakeShape(int shape, double scale, const SyntheticObjectsOptions& options) {
  const double e = options.max_edge_m;
  switch (shape) {
    case 0:
      return MakeLBlock(0.12 * scale, 0.08 * scale, 0.04 * scale, 0.05 * scale, e);
    case 1:
      return MakeCylinder(0.035 * scale, 0.11 * scale, options.cylinder_segments, e);
    case 2:
      return MakeBoxWithHandle(0.09 * scale, 0.06 * scale, 0.05 * scale, 0.03 * scale, 0.02 * scale,
                                         0.025 * scale, e);
    default:
      return MakeBox(0.10 * scale, 0.07 * scale, 0.035 * scale, e);
  }
}

constexpr std::array<const char*, kNumShapes> kShapeNames = {"l_block", "can", "handle_box", "box"};
constexpr std::array<bool, kNumShapes> kShapeSymmetric = {false, true, false, true};

cv::Vec3b ObjectColor(int obj_id) {
  static constexpr std::array<std::array<unsigned char, 3>, 8> kPalette = {{{220, 60, 50},
                                                                            {60, 160, 220},
                                                                            {240, 190, 40},
                                                                            {80, 190, 90},
                                                                            {180, 80, 200},
                                                                            {240, 130, 40},
                                                                            {60, 200, 190},
                                                                            {200, 200, 200}}};
  const auto& c = kPalette[static_cast<std::size_t>((obj_id - 1) % static_cast<int>(kPalette.size()))];
  return {c[0], c[1], c[2]};
}

const cv::Vec3b kTableColor(150, 135, 110);

util::Status ValidateSceneOptions(const SyntheticSceneOptions& o) {
  if (o.width <= 0 || o.height <= 0) return util::InvalidArgument("width and height must be positive");
  if (!(o.fx > 0) || !(o.fy > 0)) return util::InvalidArgument("fx and fy must be positive");
  if (o.objects_per_frame < 0) return util::InvalidArgument("objects_per_frame must be >= 0");
  if (!(o.min_depth_m > 0) || !(o.max_depth_m >= o.min_depth_m)) {
    return util::InvalidArgument("need 0 < min_depth_m <= max_depth_m");
  }
  if (!(o.max_disc_overlap >= 0 && o.max_disc_overlap < 1)) {
    return util::InvalidArgument("max_disc_overlap must be in [0, 1)");
  }
  if (!(o.min_visible_fraction >= 0 && o.min_visible_fraction <= 1)) {
    return util::InvalidArgument("min_visible_fraction must be in [0, 1]");
  }
  if (o.max_attempts_per_object < 1 || o.max_restarts < 0) {
    return util::InvalidArgument("max_attempts_per_object must be >= 1 and max_restarts >= 0");
  }
  if (!(o.table_tilt_deg >= 0 && o.table_tilt_deg <= 60)) {
    return util::InvalidArgument("table_tilt_deg must be in [0, 60]");
  }
  if (!(o.table_gap_m >= 0)) return util::InvalidArgument("table_gap_m must be >= 0");
  if (!(o.depth_noise_m >= 0)) return util::InvalidArgument("depth_noise_m must be >= 0");
  return util::Status::Ok();
}

Eigen::Matrix3d UniformRotation(std::mt19937_64& rng) {
  // K. Shoemake, "Uniform random rotations", Graphics Gems III, 1992.
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double u1 = uniform(rng), u2 = uniform(rng), u3 = uniform(rng);
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  const double two_pi = 2 * std::numbers::pi;
  const Eigen::Quaterniond q(b * std::cos(two_pi * u3), a * std::sin(two_pi * u2), a * std::cos(two_pi * u2),
                             b * std::sin(two_pi * u3));
  return q.normalized().toRotationMatrix();
}

struct Placement {
  int obj_id = 0;
  Eigen::Vector3d position;  // camera frame position of the object's center
  double radius_m = 0;
  double radius_px = 0;
  Eigen::Vector2d pixel;
  geometry::Rigid3d cam_from_obj;
};

int CountLabel(const cv::Mat& labels, int label) {
  int count = 0;
  for (int row = 0; row < labels.rows; ++row) {
    const int* l = labels.ptr<int>(row);
    count += static_cast<int>(std::count(l, l + labels.cols, label));
  }
  return count;
}

// True when every vertex projects inside the image, so the silhouette (inside the convex hull of
// the projected vertices) is not cut by the border.
bool InsideImage(const ObjectModel& object, const geometry::Rigid3d& cam_from_obj,
                 const geometry::CameraIntrinsics& camera) {
  const Points3d in_cam = cam_from_obj.Apply(object.vertices.cast<double>());
  for (Eigen::Index i = 0; i < in_cam.rows(); ++i) {
    const double z = in_cam(i, 2);
    if (!(z > 0)) return false;
    const double u = camera.fx * in_cam(i, 0) / z + camera.cx;
    const double v = camera.fy * in_cam(i, 1) / z + camera.cy;
    if (u < 0 || v < 0 || u > camera.width - 1 || v > camera.height - 1) return false;
  }
  return true;
}

// One placement try for `object`; false when it collides with `placed` or leaves the image.
bool TryPlace(const ObjectModel& object, const SyntheticSceneOptions& options, const geometry::CameraIntrinsics& camera,
              const std::vector<Placement>& placed, std::mt19937_64& rng, Placement& out) {
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const Eigen::Matrix3d rotation = UniformRotation(rng);
  const double z = options.min_depth_m + (options.max_depth_m - options.min_depth_m) * uniform(rng);
  const double r = object.radius;
  if (!(z > r)) return false;
  const double radius_px = kDiscMargin * std::max(camera.fx, camera.fy) * r / std::sqrt(z * z - r * r);
  const double u_lo = radius_px, u_hi = camera.width - 1 - radius_px;
  const double v_lo = radius_px, v_hi = camera.height - 1 - radius_px;
  const double su = uniform(rng), sv = uniform(rng);
  if (u_lo > u_hi || v_lo > v_hi) return false;
  const Eigen::Vector2d pixel(u_lo + (u_hi - u_lo) * su, v_lo + (v_hi - v_lo) * sv);
  const Eigen::Vector3d position(z * (pixel.x() - camera.cx) / camera.fx, z * (pixel.y() - camera.cy) / camera.fy, z);
  for (const Placement& other : placed) {
    const double allowed = (1 - options.max_disc_overlap) * (radius_px + other.radius_px);
    if ((pixel - other.pixel).norm() < allowed) return false;
    if ((position - other.position).norm() < r + other.radius_m) return false;
  }
  out.obj_id = object.obj_id;
  out.position = position;
  out.radius_m = r;
  out.radius_px = radius_px;
  out.pixel = pixel;
  out.cam_from_obj.rotation = rotation;
  out.cam_from_obj.translation = position - rotation * object.center;
  return InsideImage(object, out.cam_from_obj, camera);
}

// Two triangles of the plane m·x = k (m = (0, sin t, cos t), pointing away from the camera),
// covering the view with a 10% margin on every side.
util::Result<geometry::TriangleMesh> TableMesh(const SyntheticSceneOptions& options,
                                               const geometry::CameraIntrinsics& camera,
                                               const std::vector<Placement>& placed) {
  const double tilt = options.table_tilt_deg * std::numbers::pi / 180;
  const Eigen::Vector3d m(0, std::sin(tilt), std::cos(tilt));
  double k = 0;
  for (const Placement& p : placed) k = std::max(k, m.dot(p.position) + p.radius_m);
  k += options.table_gap_m;
  geometry::TriangleMesh mesh;
  mesh.vertices.resize(4, 3);
  const std::array<std::array<double, 2>, 4> corners = {{{-0.1, -0.1}, {1.1, -0.1}, {1.1, 1.1}, {-0.1, 1.1}}};
  for (int i = 0; i < 4; ++i) {
    const double u = corners[static_cast<std::size_t>(i)][0] * camera.width;
    const double v = corners[static_cast<std::size_t>(i)][1] * camera.height;
    const Eigen::Vector3d ray((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1);
    const double along = m.dot(ray);
    if (!(along > 1e-3)) return util::InvalidArgument("the table plane does not cover the view: lower table_tilt_deg");
    mesh.vertices.row(i) = (ray * (k / along)).cast<float>().transpose();
  }
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 3;
  return mesh;
}

}  // namespace

geometry::TriangleMesh ObjectMesh(const ObjectModel& object) { return {object.vertices, object.faces}; }

util::Result<ObjectSet> MakeSyntheticObjects(int num_objects, const SyntheticObjectsOptions& options) {
  if (num_objects < 1) return util::InvalidArgument("num_objects must be >= 1");
  if (options.num_keypoints < 0) return util::InvalidArgument("num_keypoints must be >= 0");
  if (!(options.max_edge_m >= 0)) return util::InvalidArgument("max_edge_m must be >= 0");
  if (options.cylinder_segments < 3) return util::InvalidArgument("cylinder_segments must be >= 3");
  ObjectSet objects;
  for (int id = 1; id <= num_objects; ++id) {
    const int shape = (id - 1) % kNumShapes;
    const int cycle = (id - 1) / kNumShapes;
    const geometry::TriangleMesh mesh = MakeShape(shape, std::pow(kCycleScale, cycle), options);
    ObjectModel object;
    object.obj_id = id;
    object.name = std::string(kShapeNames[static_cast<std::size_t>(shape)]) +
                  (cycle > 0 ? "_" + std::to_string(cycle + 1) : std::string());
    object.vertices = mesh.vertices;
    object.faces = mesh.faces;
    util::Result<Points3d> keypoints = geometry::SelectKeypoints(mesh.vertices, options.num_keypoints);
    if (!keypoints.ok()) return keypoints.status();
    object.keypoints = std::move(keypoints).value();
    const geometry::ModelInfo info = geometry::ComputeModelInfo(mesh.vertices);
    object.center = info.center;
    object.diameter = info.diameter;
    object.radius = info.radius;
    object.symmetric = kShapeSymmetric[static_cast<std::size_t>(shape)];
    objects.emplace(id, std::move(object));
  }
  return objects;
}

util::Result<Frame> RenderSyntheticFrame(const ObjectSet& objects, const SyntheticSceneOptions& options,
                                         std::uint64_t seed) {
  PV_RETURN_IF_ERROR(ValidateSceneOptions(options));
  if (objects.empty()) return util::InvalidArgument("the object set is empty");
  for (const auto& [id, object] : objects) {
    if (id != object.obj_id || id < 1) return util::InvalidArgument("object ids must be >= 1 and match their keys");
    PV_RETURN_IF_ERROR(geometry::ValidateMesh(ObjectMesh(object)));
    if (object.faces.rows() == 0) return util::InvalidArgument("object " + std::to_string(id) + " has no faces");
  }
  geometry::CameraIntrinsics camera;
  camera.fx = options.fx;
  camera.fy = options.fy;
  camera.cx = options.cx;
  camera.cy = options.cy;
  camera.width = options.width;
  camera.height = options.height;

  std::mt19937_64 rng(seed);
  std::vector<int> ids;
  for (const auto& entry : objects) ids.push_back(entry.first);
  if (options.objects_per_frame > 0 && options.objects_per_frame < static_cast<int>(ids.size())) {
    std::shuffle(ids.begin(), ids.end(), rng);
    ids.resize(static_cast<std::size_t>(options.objects_per_frame));
    std::sort(ids.begin(), ids.end());
  }

  // Two rasterisers for the whole call: fresh 640×480 buffers cost page faults on every first
  // touch, which dominate the frame time when allocated per object.
  util::Result<render::Rasterizer> scene = render::Rasterizer::Create(camera);
  if (!scene.ok()) return scene.status();
  util::Result<render::Rasterizer> alone = render::Rasterizer::Create(camera);
  if (!alone.ok()) return alone.status();
  for (int restart = 0; restart <= options.max_restarts; ++restart) {
    std::vector<Placement> placed;
    bool complete = true;
    for (const int id : ids) {
      Placement placement;
      bool ok = false;
      for (int attempt = 0; attempt < options.max_attempts_per_object && !ok; ++attempt) {
        ok = TryPlace(objects.at(id), options, camera, placed, rng, placement);
      }
      if (!ok) {
        complete = false;
        break;
      }
      placed.push_back(placement);
    }
    if (!complete) continue;

    scene->Clear();
    for (const Placement& p : placed) {
      PV_RETURN_IF_ERROR(
          scene->Draw(ObjectMesh(objects.at(p.obj_id)), p.cam_from_obj, p.obj_id, ObjectColor(p.obj_id)));
    }
    // Every object must keep min_visible_fraction of its own silhouette.
    bool visible = true;
    for (const Placement& p : placed) {
      alone->Clear();
      PV_RETURN_IF_ERROR(
          alone->Draw(ObjectMesh(objects.at(p.obj_id)), p.cam_from_obj, p.obj_id, ObjectColor(p.obj_id)));
      const int silhouette = CountLabel(alone->labels(), p.obj_id);
      const int shown = CountLabel(scene->labels(), p.obj_id);
      if (silhouette == 0 || shown < options.min_visible_fraction * silhouette) {
        visible = false;
        break;
      }
    }
    if (!visible) continue;
    if (options.table) {
      util::Result<geometry::TriangleMesh> table = TableMesh(options, camera, placed);
      if (!table.ok()) return table.status();
      PV_RETURN_IF_ERROR(scene->Draw(*table, geometry::Rigid3d(), 0, kTableColor));
    }

    Frame frame;
    frame.camera = camera;
    frame.frame_id = "synthetic_" + std::to_string(seed);
    // The buffers are handed over, not copied: `scene` is not drawn into again.
    frame.rgb = scene->rgb();
    frame.depth = scene->depth();
    frame.label_map = scene->labels();
    for (const Placement& p : placed) frame.ground_truth.push_back({p.obj_id, p.cam_from_obj});
    if (options.depth_noise_m > 0) {
      std::normal_distribution<float> noise(0.0f, static_cast<float>(options.depth_noise_m));
      for (int row = 0; row < frame.depth.rows; ++row) {
        auto* d = frame.depth.ptr<float>(row);
        for (int col = 0; col < frame.depth.cols; ++col) {
          if (d[col] > 0) d[col] = std::max(1e-3f, d[col] + noise(rng));
        }
      }
    }
    return frame;
  }
  return util::Degenerate("no placement of " + std::to_string(ids.size()) +
                          " objects met the visibility constraints; lower the object count or widen the depth range");
}

}  // namespace posevote::synth
