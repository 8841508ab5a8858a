#include "posevote/render/rasterizer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <vector>

#include "posevote/util/parallel_for.h"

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
  EdgeFunction() = default;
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
// order so that the two faces sharing the edge get the identical point. `weight_q` is the
// interpolation weight of q (the point is (1 − weight_q)·p + weight_q·q).
Eigen::Vector3d ClipPoint(const Eigen::Vector3d& p, const Eigen::Vector3d& q, double near, double& weight_q) {
  const bool p_first = std::lexicographical_compare(p.data(), p.data() + 3, q.data(), q.data() + 3);
  const Eigen::Vector3d& lo = p_first ? p : q;
  const Eigen::Vector3d& hi = p_first ? q : p;
  const double t = (near - lo.z()) / (hi.z() - lo.z());
  Eigen::Vector3d r = lo + t * (hi - lo);
  r.z() = near;
  weight_q = p_first ? t : 1 - t;
  return r;
}

enum class ColorSource { kBase, kVertex, kTexture };

// A triangle corner in the camera frame with its colour attributes.
struct Corner {
  Eigen::Vector3d x;
  Eigen::Vector3d color = Eigen::Vector3d::Zero();  // kVertex: RGB 0–255
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();     // kTexture
};

Corner Lerp(const Corner& p, const Corner& q, double weight_q, const Eigen::Vector3d& x) {
  return {x, (1 - weight_q) * p.color + weight_q * q.color, (1 - weight_q) * p.uv + weight_q * q.uv};
}

// One clipped triangle set up for rasterisation: screen points (sampling grid shifted by half
// a pixel so that integer (col, row) is the pixel centre), edges, owned boundaries, the pixel
// range and the shading.
struct Prepared {
  std::array<EdgeFunction, 3> edge;
  std::array<bool, 3> owns{};
  double orientation = 1;
  std::array<double, 3> inv_z{};
  std::array<Eigen::Vector3d, 3> color;
  std::array<Eigen::Vector2d, 3> uv;
  double intensity = 1;
  cv::Vec3b flat_rgb;
  int col_begin = 0, col_end = -1, row_begin = 0, row_end = -1;
};

// Bilinear texture lookup with wrapping; (u, v) with v up.
Eigen::Vector3d SampleTexture(const cv::Mat& texture, const Eigen::Vector2d& uv) {
  const int w = texture.cols, h = texture.rows;
  const double x = uv.x() * w - 0.5, y = (1 - uv.y()) * h - 0.5;
  if (!std::isfinite(x) || !std::isfinite(y)) return Eigen::Vector3d::Zero();
  const double x0 = std::floor(x), y0 = std::floor(y);
  const double ax = x - x0, ay = y - y0;
  const auto wrap = [](double i, int n) {
    const double m = std::fmod(i, static_cast<double>(n));
    return static_cast<int>(m < 0 ? m + n : m);
  };
  const int c0 = wrap(x0, w), c1 = wrap(x0 + 1, w), r0 = wrap(y0, h), r1 = wrap(y0 + 1, h);
  const cv::Vec3b& p00 = texture.at<cv::Vec3b>(r0, c0);
  const cv::Vec3b& p01 = texture.at<cv::Vec3b>(r0, c1);
  const cv::Vec3b& p10 = texture.at<cv::Vec3b>(r1, c0);
  const cv::Vec3b& p11 = texture.at<cv::Vec3b>(r1, c1);
  Eigen::Vector3d out;
  for (int ch = 0; ch < 3; ++ch) {
    out[ch] = (1 - ay) * ((1 - ax) * p00[ch] + ax * p01[ch]) + ay * ((1 - ax) * p10[ch] + ax * p11[ch]);
  }
  return out;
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
  if (options.num_threads < 1) return util::InvalidArgument("num_threads must be at least 1");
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
  MeshAppearance appearance;
  appearance.base_rgb = base_rgb;
  return Draw(mesh, cam_from_obj, label, appearance);
}

util::Status Rasterizer::Draw(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj, int label,
                              const MeshAppearance& appearance) {
  PV_RETURN_IF_ERROR(geometry::ValidateMesh(mesh));
  const Eigen::Index num_vertices = mesh.vertices.rows();
  ColorSource source = ColorSource::kBase;
  if (appearance.texcoords.rows() > 0 && !appearance.texture.empty()) {
    if (appearance.texcoords.rows() != num_vertices) {
      return util::InvalidArgument("texture coordinates have " + std::to_string(appearance.texcoords.rows()) +
                                   " rows for " + std::to_string(num_vertices) + " vertices");
    }
    if (appearance.texture.type() != CV_8UC3) return util::InvalidArgument("the texture must be CV_8UC3 (RGB)");
    source = ColorSource::kTexture;
  } else if (appearance.vertex_colors.rows() > 0) {
    if (appearance.vertex_colors.rows() != num_vertices) {
      return util::InvalidArgument("vertex colours have " + std::to_string(appearance.vertex_colors.rows()) +
                                   " rows for " + std::to_string(num_vertices) + " vertices");
    }
    source = ColorSource::kVertex;
  }
  const Points3d in_cam = cam_from_obj.Apply(mesh.vertices.cast<double>());
  const double near = options_.near_m;
  const auto corner_of = [&](int vertex) {
    Corner c{in_cam.row(vertex).transpose()};
    if (source == ColorSource::kVertex) c.color = appearance.vertex_colors.row(vertex).cast<double>().transpose();
    if (source == ColorSource::kTexture) c.uv = appearance.texcoords.row(vertex).cast<double>().transpose();
    return c;
  };

  std::vector<Prepared> triangles;
  triangles.reserve(static_cast<std::size_t>(mesh.faces.rows()));
  const auto prepare = [&](const Corner& a, const Corner& b, const Corner& c, double intensity, const cv::Vec3b& flat) {
    const std::array<const Corner*, 3> p = {&a, &b, &c};
    std::array<ScreenPoint, 3> s;
    Prepared t;
    for (int i = 0; i < 3; ++i) {
      // − 0.5: integer (col, row) of the sampling grid is the pixel centre (col + 0.5, row + 0.5).
      s[i] = {camera_.fx * p[i]->x.x() / p[i]->x.z() + camera_.cx - 0.5,
              camera_.fy * p[i]->x.y() / p[i]->x.z() + camera_.cy - 0.5};
      t.inv_z[i] = 1.0 / p[i]->x.z();
      t.color[i] = p[i]->color;
      t.uv[i] = p[i]->uv;
      if (!std::isfinite(s[i].u) || !std::isfinite(s[i].v)) return;
    }
    // Edge i is opposite vertex i, so its function is the (unnormalised) barycentric weight of i.
    t.edge = {EdgeFunction(s[1], s[2]), EdgeFunction(s[2], s[0]), EdgeFunction(s[0], s[1])};
    const double area = t.edge[2].Evaluate(t.edge[2].RowTerm(s[2].v), s[2].u);
    if (area == 0 || !std::isfinite(area)) return;
    t.orientation = area > 0 ? 1.0 : -1.0;
    for (int i = 0; i < 3; ++i) {
      t.owns[i] = OwnsBoundary(t.orientation * t.edge[i].GradU(), t.orientation * t.edge[i].GradV());
    }
    // Clamped to the image before the conversion to int, which huge near-plane coordinates
    // would otherwise overflow.
    const double width = camera_.width, height = camera_.height;
    const double u_min = std::min({s[0].u, s[1].u, s[2].u}), u_max = std::max({s[0].u, s[1].u, s[2].u});
    const double v_min = std::min({s[0].v, s[1].v, s[2].v}), v_max = std::max({s[0].v, s[1].v, s[2].v});
    t.col_begin = static_cast<int>(std::ceil(std::clamp(u_min, 0.0, width)));
    t.col_end = static_cast<int>(std::floor(std::clamp(u_max, -1.0, width - 1)));
    t.row_begin = static_cast<int>(std::ceil(std::clamp(v_min, 0.0, height)));
    t.row_end = static_cast<int>(std::floor(std::clamp(v_max, -1.0, height - 1)));
    if (t.col_begin > t.col_end || t.row_begin > t.row_end) return;
    t.intensity = intensity;
    t.flat_rgb = flat;
    triangles.push_back(t);
  };

  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const std::array<Corner, 3> corner = {corner_of(mesh.faces(f, 0)), corner_of(mesh.faces(f, 1)),
                                          corner_of(mesh.faces(f, 2))};
    Eigen::Vector3d normal = (corner[1].x - corner[0].x).cross(corner[2].x - corner[0].x);
    const double length = normal.norm();
    if (!(length > 0)) continue;
    normal /= length;
    // The camera centre is the origin, so the face looks away from it when n · a > 0.
    const bool back_facing = normal.dot(corner[0].x) > 0;
    if (back_facing && options_.cull_back_faces) continue;
    if (back_facing) normal = -normal;
    const double intensity = options_.ambient + (1 - options_.ambient) * std::max(0.0, normal.dot(light_direction_));
    cv::Vec3b shaded;
    for (int ch = 0; ch < 3; ++ch) {
      shaded[ch] = cv::saturate_cast<uchar>(std::lround(appearance.base_rgb[ch] * intensity));
    }

    int num_inside = 0;
    for (const Corner& p : corner) num_inside += p.x.z() >= near ? 1 : 0;
    if (num_inside == 3) {
      prepare(corner[0], corner[1], corner[2], intensity, shaded);
      continue;
    }
    if (num_inside == 0) continue;
    // Sutherland–Hodgman against Z ≥ near: a triangle becomes a triangle or a quad.
    std::array<Corner, 4> polygon;
    int size = 0;
    for (int i = 0; i < 3; ++i) {
      const Corner& p = corner[i];
      const Corner& q = corner[(i + 1) % 3];
      const bool p_in = p.x.z() >= near, q_in = q.x.z() >= near;
      if (p_in) polygon[size++] = p;
      if (p_in != q_in) {
        double weight_q = 0;
        const Eigen::Vector3d x = ClipPoint(p.x, q.x, near, weight_q);
        polygon[size++] = Lerp(p, q, weight_q, x);
      }
    }
    for (int i = 1; i + 1 < size; ++i) prepare(polygon[0], polygon[i], polygon[i + 1], intensity, shaded);
  }

  // Row bands: about four per thread, so a descheduled thread holds up little.
  const int threads = options_.num_threads;
  const int band = threads == 1 ? camera_.height : std::max(8, camera_.height / (4 * threads));
  util::ParallelFor(camera_.height, band, threads, [&](int band_begin, int band_end) {
    for (const Prepared& t : triangles) {
      const int row_begin = std::max(t.row_begin, band_begin), row_end = std::min(t.row_end, band_end - 1);
      for (int row = row_begin; row <= row_end; ++row) {
        const std::array<double, 3> row_term = {t.edge[0].RowTerm(row), t.edge[1].RowTerm(row),
                                                t.edge[2].RowTerm(row)};
        auto* depth_row = depth_.ptr<float>(row);
        auto* label_row = labels_.ptr<int>(row);
        auto* rgb_row = rgb_.ptr<cv::Vec3b>(row);
        for (int col = t.col_begin; col <= t.col_end; ++col) {
          std::array<double, 3> w{};
          bool inside = true;
          for (int i = 0; i < 3 && inside; ++i) {
            w[i] = t.orientation * t.edge[i].Evaluate(row_term[i], col);
            inside = w[i] > 0 || (w[i] == 0 && t.owns[i]);
          }
          if (!inside) continue;
          const double sum = w[0] + w[1] + w[2];
          const double inv = (w[0] * t.inv_z[0] + w[1] * t.inv_z[1] + w[2] * t.inv_z[2]) / sum;
          const auto z = static_cast<float>(1.0 / inv);
          if (depth_row[col] != 0 && !(z < depth_row[col])) continue;
          depth_row[col] = z;
          label_row[col] = label;
          if (source == ColorSource::kBase) {
            rgb_row[col] = t.flat_rgb;
            continue;
          }
          // Perspective-correct barycentric weights: λ_i ∝ w_i / Z_i.
          const double norm = 1.0 / (inv * sum);
          const std::array<double, 3> l = {w[0] * t.inv_z[0] * norm, w[1] * t.inv_z[1] * norm,
                                           w[2] * t.inv_z[2] * norm};
          const Eigen::Vector3d color =
              source == ColorSource::kVertex
                  ? Eigen::Vector3d(l[0] * t.color[0] + l[1] * t.color[1] + l[2] * t.color[2])
                  : SampleTexture(appearance.texture, l[0] * t.uv[0] + l[1] * t.uv[1] + l[2] * t.uv[2]);
          for (int ch = 0; ch < 3; ++ch) {
            rgb_row[col][ch] = cv::saturate_cast<uchar>(std::lround(color[ch] * t.intensity));
          }
        }
      }
    }
  });
  return util::Status::Ok();
}

util::Result<cv::Mat> RenderDepth(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& cam_from_obj,
                                  const geometry::CameraIntrinsics& camera) {
  util::Result<Rasterizer> rasterizer = Rasterizer::Create(camera);
  if (!rasterizer.ok()) return rasterizer.status();
  PV_RETURN_IF_ERROR(rasterizer->Draw(mesh, cam_from_obj, 1, cv::Vec3b(255, 255, 255)));
  return rasterizer->depth();
}

}  // namespace posevote::render
