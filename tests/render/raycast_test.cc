// The rasteriser against an independent exact ray cast through every pixel centre
// (u + 0.5, v + 0.5): analytic box (slab method) and sphere intersections, a brute-force
// Möller–Trumbore cast of whole meshes (depth, labels, interpolated vertex colours and texture
// colours), and bit-identical output for any thread count.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <random>
#include <vector>

#include "posevote/geometry/mesh.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

#include "render_test_util.h"

namespace posevote::render {
namespace {

using geometry::CameraIntrinsics;
using geometry::Rigid3d;
using geometry::TriangleMesh;

using testing::YcbCamera;

using testing::PixelRay;

Rigid3d RandomPoseInView(std::mt19937_64& rng, double min_z, double max_z) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Rigid3d pose;
  pose.rotation =
      Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized().toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.12 * (uniform(rng) - 0.5), 0.09 * (uniform(rng) - 0.5),
                                     min_z + (max_z - min_z) * uniform(rng));
  return pose;
}

// Ray origin 0, direction d (camera frame) against the box |x_obj| ≤ half posed by cam_from_obj:
// the entry Z, and the margin of the hit (how far, in slab parameter, the entry is from the
// box's silhouette: small means a ray grazing an edge). nullopt: a miss.
struct BoxHit {
  double z;
  double margin;
};
std::optional<BoxHit> RayBox(const Eigen::Vector3d& d, const Rigid3d& cam_from_obj, const Eigen::Vector3d& half) {
  const Rigid3d obj_from_cam = cam_from_obj.Inverse();
  const Eigen::Vector3d o = obj_from_cam.translation;
  const Eigen::Vector3d dir = obj_from_cam.rotation * d;
  double t_near = -std::numeric_limits<double>::infinity(), t_far = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double t1 = (-half[a] - o[a]) / dir[a], t2 = (half[a] - o[a]) / dir[a];
    t_near = std::max(t_near, std::min(t1, t2));
    t_far = std::min(t_far, std::max(t1, t2));
  }
  if (t_near > t_far || t_far <= 0) return std::nullopt;
  return BoxHit{t_near * d.z(), t_far - t_near};
}

TEST(RayCastTest, BoxDepthIsTheAnalyticSlabIntersection) {
  const CameraIntrinsics camera = YcbCamera();
  const Eigen::Vector3d size(0.1, 0.07, 0.045);
  const TriangleMesh box = synth::MakeBox(size.x(), size.y(), size.z(), 0.02);
  std::mt19937_64 rng(21);
  for (int trial = 0; trial < 8; ++trial) {
    const Rigid3d pose = RandomPoseInView(rng, 0.4, 1.2);
    const cv::Mat depth = RenderDepth(box, pose, camera).value();
    int covered = 0, grazing = 0;
    double max_error = 0;
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        const Eigen::Vector3d ray = PixelRay(camera, u, v);
        const std::optional<BoxHit> hit = RayBox(ray, pose, 0.5 * size);
        const float d = depth.at<float>(v, u);
        // A hit whose slab interval is shorter than 1e-6 m grazes the silhouette: either answer
        // is right there, and so is a miss within the same distance of the box.
        const bool near_edge = hit && hit->margin < 1e-6;
        const bool near_miss = !hit && RayBox(ray, pose, 0.5 * size + Eigen::Vector3d::Constant(1e-7)).has_value();
        if (near_edge || near_miss) {
          ++grazing;
          continue;
        }
        ASSERT_EQ(d > 0, hit.has_value()) << "trial " << trial << " pixel (" << u << ", " << v << ")";
        if (hit) {
          // Float vertices (~3e-9 m) and float depth storage (~6e-8 m at 1 m).
          max_error = std::max(max_error, std::abs(d - hit->z));
          ++covered;
        }
      }
    }
    EXPECT_GT(covered, 1000);
    EXPECT_LT(grazing, 20);
    EXPECT_LT(max_error, 2e-6) << "trial " << trial;
  }
}

// An icosphere of radius r: the icosahedron subdivided `levels` times, vertices on the sphere.
TriangleMesh Icosphere(double radius, int levels) {
  const double g = (1 + std::sqrt(5.0)) / 2;
  std::vector<Eigen::Vector3d> vertices = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                                           {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  std::vector<std::array<int, 3>> faces = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                           {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                           {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                           {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& v : vertices) v.normalize();
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<int, int>, int> midpoints;
    const auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto [it, inserted] = midpoints.try_emplace(key, static_cast<int>(vertices.size()));
      if (inserted) vertices.push_back((vertices[a] + vertices[b]).normalized());
      return it->second;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& f : faces) {
      const int ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
      next.insert(next.end(), {{f[0], ab, ca}, {f[1], bc, ab}, {f[2], ca, bc}, {ab, bc, ca}});
    }
    faces = next;
  }
  TriangleMesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (std::size_t i = 0; i < vertices.size(); ++i) mesh.vertices.row(i) = (radius * vertices[i]).cast<float>().transpose();
  mesh.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t i = 0; i < faces.size(); ++i) mesh.faces.row(i) << faces[i][0], faces[i][1], faces[i][2];
  return mesh;
}

TEST(RayCastTest, SphereMatchesTheAnalyticIntersectionWithinTheTessellation) {
  // The icosphere is inscribed in the sphere: its surface lies between radius r·cos(θ) and r,
  // θ the largest angle from a face's centre to its corners (≈ 0.019 rad at level 5), so along a
  // ray meeting the sphere at incidence α the rendered depth is behind the analytic one by at
  // most r·(1 − cos θ)/cos α, and no centre outside the sphere is covered.
  const CameraIntrinsics camera = YcbCamera();
  const double r = 0.05;
  const TriangleMesh sphere = Icosphere(r, 5);
  double cos_theta = 1;
  for (Eigen::Index f = 0; f < sphere.faces.rows(); ++f) {
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) centre += sphere.vertices.row(sphere.faces(f, i)).cast<double>().transpose();
    centre.normalize();
    for (int i = 0; i < 3; ++i) {
      cos_theta = std::min(cos_theta, centre.dot(sphere.vertices.row(sphere.faces(f, i)).cast<double>().normalized()));
    }
  }
  const Eigen::Vector3d c(0.03, -0.02, 0.7);
  Rigid3d pose;
  pose.translation = c;
  const cv::Mat depth = RenderDepth(sphere, pose, camera).value();
  int covered = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d d = PixelRay(camera, u, v).normalized();
      // Distance from the sphere centre to the ray, and the near intersection along d.
      const double along = d.dot(c), miss = std::sqrt(std::max(0.0, c.squaredNorm() - along * along));
      const float z = depth.at<float>(v, u);
      if (miss > r) {
        ASSERT_EQ(z, 0) << "pixel (" << u << ", " << v << ") outside the sphere";
        continue;
      }
      if (miss > 0.97 * r * cos_theta) continue;  // the silhouette band of the polyhedron
      ASSERT_GT(z, 0) << "pixel (" << u << ", " << v << ")";
      const double t = along - std::sqrt(r * r - miss * miss);
      const double cos_incidence = std::sqrt(1 - (miss / r) * (miss / r));
      const double analytic_z = t * d.z();
      ASSERT_GE(z, analytic_z - 1e-6) << "pixel (" << u << ", " << v << ")";
      ASSERT_LE(z, analytic_z + r * (1 - cos_theta) / cos_incidence + 1e-6) << "pixel (" << u << ", " << v << ")";
      ++covered;
    }
  }
  EXPECT_GT(covered, 10000);
}

// --- Brute-force mesh ray cast --------------------------------------------------------------

struct MeshHit {
  double t = std::numeric_limits<double>::infinity();  // along the ray (Z, the ray has z = 1)
  int object = -1;
  int face = -1;
  double b1 = 0, b2 = 0;  // barycentric weights of corners 1 and 2
  double min_weight = 0;  // smallest barycentric weight: near 0 means near an edge
  double runner_up = std::numeric_limits<double>::infinity();  // next nearest hit of another face
};

// Möller–Trumbore against every face of every posed mesh.
MeshHit CastRay(const Eigen::Vector3d& d, const std::vector<Points3d>& posed, const std::vector<TriangleMesh>& meshes) {
  MeshHit best;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    for (Eigen::Index f = 0; f < meshes[m].faces.rows(); ++f) {
      const Eigen::Vector3d a = posed[m].row(meshes[m].faces(f, 0)).transpose();
      const Eigen::Vector3d b = posed[m].row(meshes[m].faces(f, 1)).transpose();
      const Eigen::Vector3d c = posed[m].row(meshes[m].faces(f, 2)).transpose();
      const Eigen::Vector3d e1 = b - a, e2 = c - a, p = d.cross(e2);
      const double det = e1.dot(p);
      if (std::abs(det) < 1e-18) continue;
      const Eigen::Vector3d s = -a;
      const double b1 = s.dot(p) / det;
      const Eigen::Vector3d q = s.cross(e1);
      const double b2 = d.dot(q) / det;
      const double t = e2.dot(q) / det;
      const double min_weight = std::min({b1, b2, 1 - b1 - b2});
      if (min_weight < -1e-9 || t <= 0) continue;
      if (t < best.t) {
        best.runner_up = best.t;
        best = {t, static_cast<int>(m), static_cast<int>(f), b1, b2, min_weight, best.runner_up};
      } else {
        best.runner_up = std::min(best.runner_up, t);
      }
    }
  }
  return best;
}

TEST(RayCastTest, MeshesMatchABruteForceRayCastWithVertexColours) {
  // Two overlapping posed meshes (an L block and a box with a handle), each with random vertex
  // colours: depth, label and interpolated colour of every pixel against the ray cast. Pixels
  // whose ray passes within 1e-6 (barycentric) of an edge, or whose two nearest surfaces are
  // within 1e-6 m (a tie), may go either way and are skipped.
  const CameraIntrinsics camera = {600, 600, 80.3, 60.7, 160, 120};
  const std::vector<TriangleMesh> meshes = {synth::MakeLBlock(0.12, 0.08, 0.04, 0.05, 0.02),
                                            synth::MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025, 0.02)};
  std::mt19937_64 rng(8);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 4; ++trial) {
    Rasterizer rasterizer = Rasterizer::Create(camera).value();
    std::vector<Points3d> posed;
    std::vector<MeshAppearance> looks(meshes.size());
    std::vector<Points3d> face_normals;
    for (std::size_t m = 0; m < meshes.size(); ++m) {
      Rigid3d pose = RandomPoseInView(rng, 0.5, 0.8);
      pose.translation.head<2>() *= 0.3;  // keep them overlapping
      posed.push_back(pose.Apply(meshes[m].vertices.cast<double>()));
      looks[m].vertex_colors.resize(meshes[m].vertices.rows(), 3);
      for (Eigen::Index i = 0; i < looks[m].vertex_colors.size(); ++i) {
        looks[m].vertex_colors.data()[i] = static_cast<std::uint8_t>(byte(rng));
      }
      ASSERT_TRUE(rasterizer.Draw(meshes[m], pose, static_cast<int>(m) + 1, looks[m]).ok());
    }
    const RasterizerOptions& options = rasterizer.options();
    const Eigen::Vector3d light = options.light_direction.normalized();
    int checked = 0, overlap_pixels = 0;
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        const MeshHit hit = CastRay(PixelRay(camera, u, v), posed, meshes);
        const float z = rasterizer.depth().at<float>(v, u);
        if (hit.object < 0) {
          ASSERT_EQ(z, 0) << "pixel (" << u << ", " << v << ")";
          continue;
        }
        if (hit.min_weight < 1e-6 || hit.runner_up - hit.t < 1e-6) continue;
        ASSERT_GT(z, 0) << "pixel (" << u << ", " << v << ")";
        ASSERT_NEAR(z, hit.t, 2e-6);
        ASSERT_EQ(rasterizer.labels().at<int>(v, u), hit.object + 1);
        overlap_pixels += std::isfinite(hit.runner_up) && hit.runner_up > hit.t + 0.01 ? 1 : 0;
        // Colour: the vertex colours at the hit's barycentric weights, times the face's Lambert
        // factor (rounded to integers: ±1).
        const TriangleMesh& mesh = meshes[hit.object];
        const std::array<int, 3> corner = {mesh.faces(hit.face, 0), mesh.faces(hit.face, 1), mesh.faces(hit.face, 2)};
        const std::array<double, 3> weight = {1 - hit.b1 - hit.b2, hit.b1, hit.b2};
        const Points3d& p = posed[hit.object];
        Eigen::Vector3d n =
            (p.row(corner[1]) - p.row(corner[0])).transpose().cross((p.row(corner[2]) - p.row(corner[0])).transpose());
        n.normalize();
        if (n.dot(p.row(corner[0]).transpose()) > 0) n = -n;
        const double intensity = options.ambient + (1 - options.ambient) * std::max(0.0, n.dot(light));
        const cv::Vec3b rgb = rasterizer.rgb().at<cv::Vec3b>(v, u);
        for (int ch = 0; ch < 3; ++ch) {
          double expected = 0;
          for (int i = 0; i < 3; ++i) expected += weight[i] * looks[hit.object].vertex_colors(corner[i], ch);
          ASSERT_NEAR(rgb[ch], expected * intensity, 1.0) << "pixel (" << u << ", " << v << ") channel " << ch;
        }
        ++checked;
      }
    }
    EXPECT_GT(checked, 1000) << "trial " << trial;
    EXPECT_GT(overlap_pixels, 0) << "trial " << trial << ": the meshes should occlude each other somewhere";
  }
}

TEST(RayCastTest, TextureColourIsTheBilinearLookupAtTheRayHit) {
  // A tilted quad with texture coordinates (0,0)…(1,1) over a random 8×6 texture: each covered
  // pixel's colour is the bilinear texel lookup at the ray's hit (u right, v up), × shading.
  const CameraIntrinsics camera = {500, 500, 64, 48, 128, 96};
  TriangleMesh quad;
  quad.vertices.resize(4, 3);
  quad.vertices << -0.05, -0.04, 0, 0.05, -0.04, 0, 0.05, 0.04, 0, -0.05, 0.04, 0;
  quad.faces.resize(2, 3);
  quad.faces << 0, 1, 2, 0, 2, 3;
  MeshAppearance look;
  look.texcoords.resize(4, 2);
  look.texcoords << 0, 0, 1, 0, 1, 1, 0, 1;
  look.texture = cv::Mat(6, 8, CV_8UC3);
  cv::setRNGSeed(4);
  cv::randu(look.texture, 0, 256);
  Rigid3d pose;
  pose.rotation = Eigen::AngleAxisd(0.5, Eigen::Vector3d(0.3, 1, 0).normalized()).toRotationMatrix();
  pose.translation = {0.0, 0.0, 0.5};
  Rasterizer rasterizer = Rasterizer::Create(camera).value();
  ASSERT_TRUE(rasterizer.Draw(quad, pose, 1, look).ok());
  const Eigen::Vector3d normal = pose.rotation.col(2);
  const Eigen::Vector3d toward = normal.dot(pose.translation) > 0 ? -normal : normal;
  const double intensity =
      rasterizer.options().ambient +
      (1 - rasterizer.options().ambient) * std::max(0.0, toward.dot(rasterizer.options().light_direction.normalized()));
  int checked = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      if (rasterizer.depth().at<float>(v, u) == 0) continue;
      // The hit in object coordinates: the plane z_obj = 0.
      const Eigen::Vector3d d = PixelRay(camera, u, v);
      const double t = normal.dot(pose.translation) / normal.dot(d);
      const Eigen::Vector3d x = pose.Inverse() * (t * d);
      const double tu = (x.x() + 0.05) / 0.1, tv = (x.y() + 0.04) / 0.08;
      if (tu < 1e-3 || tu > 1 - 1e-3 || tv < 1e-3 || tv > 1 - 1e-3) continue;
      const double px = tu * 8 - 0.5, py = (1 - tv) * 6 - 0.5;
      const int x0 = static_cast<int>(std::floor(px)), y0 = static_cast<int>(std::floor(py));
      const double ax = px - x0, ay = py - y0;
      const auto texel = [&](int r, int c, int ch) {
        return static_cast<double>(look.texture.at<cv::Vec3b>((r + 6) % 6, (c + 8) % 8)[ch]);
      };
      const cv::Vec3b rgb = rasterizer.rgb().at<cv::Vec3b>(v, u);
      for (int ch = 0; ch < 3; ++ch) {
        const double expected = (1 - ay) * ((1 - ax) * texel(y0, x0, ch) + ax * texel(y0, x0 + 1, ch)) +
                                ay * ((1 - ax) * texel(y0 + 1, x0, ch) + ax * texel(y0 + 1, x0 + 1, ch));
        ASSERT_NEAR(rgb[ch], expected * intensity, 1.0) << "pixel (" << u << ", " << v << ")";
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(RayCastTest, OutputIsIdenticalForAnyThreadCount) {
  const CameraIntrinsics camera = YcbCamera();
  std::vector<TriangleMesh> meshes;
  std::vector<Rigid3d> poses;
  std::mt19937_64 rng(13);
  for (int i = 0; i < 12; ++i) {
    meshes.push_back(i % 3 == 0   ? synth::MakeCylinder(0.04, 0.1, 24, 0.01)
                     : i % 3 == 1 ? synth::MakeLBlock(0.12, 0.08, 0.04, 0.05, 0.01)
                                  : synth::MakeBox(0.1, 0.07, 0.035, 0.01));
    poses.push_back(RandomPoseInView(rng, 0.3, 1.0));
  }
  std::vector<MeshAppearance> looks(meshes.size());
  std::uniform_int_distribution<int> byte(0, 255);
  for (std::size_t i = 0; i < meshes.size(); ++i) {
    looks[i].vertex_colors.resize(meshes[i].vertices.rows(), 3);
    for (Eigen::Index k = 0; k < looks[i].vertex_colors.size(); ++k) {
      looks[i].vertex_colors.data()[k] = static_cast<std::uint8_t>(byte(rng));
    }
  }
  cv::Mat reference_depth, reference_labels, reference_rgb;
  for (const int threads : {1, 2, 3, 7, 16}) {
    RasterizerOptions options;
    options.num_threads = threads;
    Rasterizer rasterizer = Rasterizer::Create(camera, options).value();
    for (std::size_t i = 0; i < meshes.size(); ++i) {
      ASSERT_TRUE(rasterizer.Draw(meshes[i], poses[i], static_cast<int>(i) + 1, looks[i]).ok());
    }
    if (threads == 1) {
      reference_depth = rasterizer.depth().clone();
      reference_labels = rasterizer.labels().clone();
      reference_rgb = rasterizer.rgb().clone();
      EXPECT_GT(cv::countNonZero(reference_depth), 20000);
      continue;
    }
    EXPECT_EQ(cv::norm(rasterizer.depth(), reference_depth, cv::NORM_INF), 0) << threads << " threads";
    EXPECT_EQ(cv::norm(rasterizer.labels(), reference_labels, cv::NORM_INF), 0) << threads << " threads";
    EXPECT_EQ(cv::norm(rasterizer.rgb(), reference_rgb, cv::NORM_INF), 0) << threads << " threads";
  }
  RasterizerOptions bad;
  bad.num_threads = 0;
  EXPECT_EQ(Rasterizer::Create(camera, bad).status().code(), util::StatusCode::kInvalidArgument);
}

TEST(RayCastTest, RejectsMismatchedAppearance) {
  Rasterizer rasterizer = Rasterizer::Create(YcbCamera()).value();
  const TriangleMesh box = synth::MakeBox(0.1, 0.1, 0.1);
  MeshAppearance look;
  look.vertex_colors.resize(3, 3);
  EXPECT_EQ(rasterizer.Draw(box, Rigid3d(), 1, look).code(), util::StatusCode::kInvalidArgument);
  look = {};
  look.texcoords.resize(box.vertices.rows(), 2);
  look.texture = cv::Mat(4, 4, CV_8UC1);
  EXPECT_EQ(rasterizer.Draw(box, Rigid3d(), 1, look).code(), util::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace posevote::render
