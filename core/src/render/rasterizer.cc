#include "posevote/render/rasterizer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>

namespace posevote::render {
namespace {

struct ScreenPoint {
  double u = 0, v = 0;
};

bool LexicographicLess(const ScreenPoint& a, const ScreenPoint& b) { return a.u < b.u || (a.u == b.u && a.v < b.v); }

// The edge function of the directed edge a → b, cross(b − a, p − a), evaluated from the end
// points in lexicographic order and negated when that order is b → a. Two triangles that share
// an edge therefore get exactly opposite values at every pixel centre.
class EdgeFunction {
 public:
  EdgeFunction(const ScreenPoint& a, const ScreenPoint& b) {
    const bool forward = LexicographicLess(a, b);
    origin_ = forward ? a : b;
    const ScreenPoint& end = forward ? b : a;
    du_ = end.u - origin_.u;
    dv_ = end.v - origin_.v;
    sign_ = forward ? 1.0 : -1.0;
  }
  // The part that depends on the row only (hoisted out of the column loop; the value is the
  // same as evaluating the whole expression per pixel).
  double RowTerm(double v) const { return du_ * (v - origin_.v); }
  double Evaluate(double row_term, double u) const { return sign_ * (row_term - dv_ * (u - origin_.u)); }
  // Gradient of the function (its sign times (−dv, du)).
  double GradU() const { return -sign_ * dv_; }
  double GradV() const { return sign_ * du_; }

 private:
  ScreenPoint origin_;
  double du_ = 0, dv_ = 0, sign_ = 1;
};

// Top-left rule: with the interior on the positive side, a centre on the edge is inside when the
// edge is a "left" edge (interior toward +u) or a "top" edge (horizontal, interior toward +v,
// which is down in the image).
bool OwnsBoundary(double grad_u, double grad_v) { return grad_u > 0 || (grad_u == 0 && grad_v > 0); }

// Intersection of segment p–q with the plane Z = near, computed from the end points in a fixed
// order so that the two faces sharing the edge get the identical point.
Eigen::Vector3d ClipPoint(const Eigen::Vector3d& p, const Eigen::Vector3d& q, double near) {
  const bool p_first = std::lexicographical_compare(p.data(), p.data() + 3, q.data(), q.data() + 3);
  const Eigen::Vector3d& lo = p_first ? p : q;
  const Eigen::Vector3d& hi = p_first ? q : p;
  const double t = (near - lo.z()) / (hi.z() - lo.z());
  Eigen::Vector3d r = lo + t * (hi - lo);
  r.z() = near;
  return r;
}

}  // namespace

util::Result<Rasterizer> Rasterizer::Create(const geometry::CameraIntrinsics& camera,
                                            const RasterizerOptions& options) {
  if (camera.width <= 0 || camera.height <= 0) return util::InvalidArgument("image size must be positive");
  if (!(camera.fx > 0) || !(camera.fy > 0)) return util::InvalidArgument("camera focal lengths must be positive");
  if (!(options.near_m > 0)) return util::InvalidArgument("near_m must be positive");
  if (!(options.ambient >= 0 && options.ambient <= 1)) return util::InvalidArgument("ambient must be in [0, 1]");
  if (!(options.light_direction.norm() > 0) || !options.light_direction.allFinite()) {
    return util::InvalidArgument("light_direction must be a finite non-zero vector");
  }
  return Rasterizer(camera, options);
}

Rasterizer::Rasterizer(const geometry::CameraIntrinsics& camera, const RasterizerOptions& options)
    : camera_(camera),
      options_(options),
      light_direction_(options.light_direction.normalized()),
      depth_(camera.height, camera.width, CV_32FC1),
      labels_(camera.height, camera.width, CV_32SC1),
      rgb_(camera.height, camera.width, CV_8UC3) {
  Clear();
}

void Rasterizer::Clear() {
  // Plain loops rather than cv::Mat::setTo, which may hand the work to OpenCV's thread pool:
  // the rasteriser stays single-threaded and its latency independent of the machine's load.
  for (int row = 0; row < camera_.height; ++row) {
    std::fill_n(depth_.ptr<float>(row), camera_.width, 0.0f);
    std::fill_n(labels_.ptr<int>(row), camera_.width, 0);
    std::fill_n(rgb_.ptr<cv::Vec3b>(row), camera_.width, options_.background_rgb);
  }
}

util::Status Rasterizer::Draw(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj, int label,
                              const cv::Vec3b& base_rgb) {
  PV_RETURN_IF_ERROR(geometry::ValidateMesh(mesh));
  const Points3d in_cam = cam_from_obj.Apply(mesh.vertices.cast<double>());
  const double near = options_.near_m;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const std::array<Eigen::Vector3d, 3> corner = {in_cam.row(mesh.faces(f, 0)).transpose(),
                                                   in_cam.row(mesh.faces(f, 1)).transpose(),
                                                   in_cam.row(mesh.faces(f, 2)).transpose()};
    Eigen::Vector3d normal = (corner[1] - corner[0]).cross(corner[2] - corner[0]);
    const double length = normal.norm();
    if (!(length > 0)) continue;
    normal /= length;
    // The camera centre is the origin, so the face looks away from it when n · a > 0.
    const bool back_facing = normal.dot(corner[0]) > 0;
    if (back_facing && options_.cull_back_faces) continue;
    if (back_facing) normal = -normal;
    const double intensity = options_.ambient + (1 - options_.ambient) * std::max(0.0, normal.dot(light_direction_));
    cv::Vec3b shaded;
    for (int ch = 0; ch < 3; ++ch) shaded[ch] = cv::saturate_cast<uchar>(std::lround(base_rgb[ch] * intensity));

    int num_inside = 0;
    for (const auto& p : corner) num_inside += p.z() >= near ? 1 : 0;
    if (num_inside == 3) {
      RasterizeTriangle(corner[0], corner[1], corner[2], label, shaded);
      continue;
    }
    if (num_inside == 0) continue;
    // Sutherland–Hodgman against Z ≥ near: a triangle becomes a triangle or a quad.
    std::array<Eigen::Vector3d, 4> polygon;
    int size = 0;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d& p = corner[i];
      const Eigen::Vector3d& q = corner[(i + 1) % 3];
      const bool p_in = p.z() >= near, q_in = q.z() >= near;
      if (p_in) polygon[size++] = p;
      if (p_in != q_in) polygon[size++] = ClipPoint(p, q, near);
    }
    for (int i = 1; i + 1 < size; ++i) RasterizeTriangle(polygon[0], polygon[i], polygon[i + 1], label, shaded);
  }
  return util::Status::Ok();
}

void Rasterizer::RasterizeTriangle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                   int label, const cv::Vec3b& rgb) {
  const std::array<Eigen::Vector3d, 3> p = {a, b, c};
  std::array<ScreenPoint, 3> s;
  std::array<double, 3> inv_z{};
  for (int i = 0; i < 3; ++i) {
    s[i] = {camera_.fx * p[i].x() / p[i].z() + camera_.cx, camera_.fy * p[i].y() / p[i].z() + camera_.cy};
    inv_z[i] = 1.0 / p[i].z();
    if (!std::isfinite(s[i].u) || !std::isfinite(s[i].v)) return;
  }
  // Edge i is opposite vertex i, so its function is the (unnormalised) barycentric weight of i.
  const std::array<EdgeFunction, 3> edge = {EdgeFunction(s[1], s[2]), EdgeFunction(s[2], s[0]),
                                            EdgeFunction(s[0], s[1])};
  const double area = edge[2].Evaluate(edge[2].RowTerm(s[2].v), s[2].u);
  if (area == 0 || !std::isfinite(area)) return;
  const double orientation = area > 0 ? 1.0 : -1.0;
  std::array<bool, 3> owns{};
  for (int i = 0; i < 3; ++i) owns[i] = OwnsBoundary(orientation * edge[i].GradU(), orientation * edge[i].GradV());

  // Clamped to the image before the conversion to int, which huge near-plane coordinates would
  // otherwise overflow.
  const double width = camera_.width, height = camera_.height;
  const double u_min = std::min({s[0].u, s[1].u, s[2].u}), u_max = std::max({s[0].u, s[1].u, s[2].u});
  const double v_min = std::min({s[0].v, s[1].v, s[2].v}), v_max = std::max({s[0].v, s[1].v, s[2].v});
  const int col_begin = static_cast<int>(std::ceil(std::clamp(u_min, 0.0, width)));
  const int col_end = static_cast<int>(std::floor(std::clamp(u_max, -1.0, width - 1)));
  const int row_begin = static_cast<int>(std::ceil(std::clamp(v_min, 0.0, height)));
  const int row_end = static_cast<int>(std::floor(std::clamp(v_max, -1.0, height - 1)));
  for (int row = row_begin; row <= row_end; ++row) {
    const std::array<double, 3> row_term = {edge[0].RowTerm(row), edge[1].RowTerm(row), edge[2].RowTerm(row)};
    auto* depth_row = depth_.ptr<float>(row);
    auto* label_row = labels_.ptr<int>(row);
    auto* rgb_row = rgb_.ptr<cv::Vec3b>(row);
    for (int col = col_begin; col <= col_end; ++col) {
      std::array<double, 3> w{};
      bool inside = true;
      for (int i = 0; i < 3 && inside; ++i) {
        w[i] = orientation * edge[i].Evaluate(row_term[i], col);
        inside = w[i] > 0 || (w[i] == 0 && owns[i]);
      }
      if (!inside) continue;
      const double sum = w[0] + w[1] + w[2];
      const double inv = (w[0] * inv_z[0] + w[1] * inv_z[1] + w[2] * inv_z[2]) / sum;
      const auto z = static_cast<float>(1.0 / inv);
      if (depth_row[col] == 0 || z < depth_row[col]) {
        depth_row[col] = z;
        label_row[col] = label;
        rgb_row[col] = rgb;
      }
    }
  }
}

util::Result<cv::Mat> RenderDepth(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj,
                                  const geometry::CameraIntrinsics& camera) {
  util::Result<Rasterizer> rasterizer = Rasterizer::Create(camera);
  if (!rasterizer.ok()) return rasterizer.status();
  PV_RETURN_IF_ERROR(rasterizer->Draw(mesh, cam_from_obj, 1, cv::Vec3b(255, 255, 255)));
  return rasterizer->depth();
}

}  // namespace posevote::render
