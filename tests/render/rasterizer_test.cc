// The z-buffer rasteriser (render/rasterizer.h) against analytic geometry. Pixel (u, v) is
// sampled at (u + 0.5, v + 0.5) (bop_toolkit's convention): PixelCentre below, PixelRay in render_test_util.h.
#include "posevote/render/rasterizer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "posevote/geometry/depth.h"
#include "posevote/geometry/mesh.h"
#include "posevote/synth/shapes.h"

#include "render_test_util.h"

namespace posevote::render {
namespace {

using geometry::CameraIntrinsics;
using geometry::Rigid3d;
using geometry::TriangleMesh;

// Dyadic intrinsics: projections of dyadic coordinates are exact, so edges through pixel centres
// can be tested exactly.
CameraIntrinsics DyadicCamera() { return {512, 512, 320, 240, 640, 480}; }
using testing::YcbCamera;

// Rectangle [x0, x1] × [y0, y1] in the object plane z = 0, two triangles sharing the diagonal.
TriangleMesh Quad(double x0, double x1, double y0, double y1) {
  TriangleMesh mesh;
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> corners;
  corners << x0, y0, 0, x1, y0, 0, x1, y1, 0, x0, y1, 0;
  mesh.vertices = corners.cast<float>();
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 3;
  return mesh;
}

Rigid3d Translation(double x, double y, double z) {
  Rigid3d pose;
  pose.translation = Eigen::Vector3d(x, y, z);
  return pose;
}

Rigid3d RandomPose(std::mt19937_64& rng, double min_z, double max_z) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Rigid3d pose;
  pose.rotation =
      Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized().toRotationMatrix();
  pose.translation =
      Eigen::Vector3d(0.1 * (uniform(rng) - 0.5), 0.08 * (uniform(rng) - 0.5), min_z + (max_z - min_z) * uniform(rng));
  return pose;
}

Rasterizer MakeRasterizer(const CameraIntrinsics& camera, const RasterizerOptions& options = {}) {
  return Rasterizer::Create(camera, options).value();
}

Eigen::Vector2d Project(const CameraIntrinsics& camera, const Eigen::Vector3d& x) {
  return {camera.fx * x.x() / x.z() + camera.cx, camera.fy * x.y() / x.z() + camera.cy};
}

// Where the rasteriser samples pixel (u, v), and the ray (Z = 1) through that point.
Eigen::Vector2d PixelCentre(int u, int v) { return {u + 0.5, v + 0.5}; }
using testing::PixelRay;

// Signed distance (pixels) of p to a convex polygon, positive inside.
double SignedDistanceToConvexPolygon(const std::vector<Eigen::Vector2d>& polygon, const Eigen::Vector2d& p) {
  double area = 0;
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % polygon.size()];
    area += a.x() * b.y() - a.y() * b.x();
  }
  const double orientation = area > 0 ? 1.0 : -1.0;
  double distance = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % polygon.size()];
    const Eigen::Vector2d e = b - a;
    const double cross = e.x() * (p.y() - a.y()) - e.y() * (p.x() - a.x());
    distance = std::min(distance, orientation * cross / e.norm());
  }
  return distance;
}

// Convex hull (Andrew's monotone chain), counter-clockwise.
std::vector<Eigen::Vector2d> ConvexHull(std::vector<Eigen::Vector2d> points) {
  std::sort(points.begin(), points.end(),
            [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> hull(2 * points.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  for (std::size_t i = points.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(hull[k - 2], hull[k - 1], points[i - 1]) <= 0) --k;
    hull[k++] = points[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

// Closest point on triangle abc to p (C. Ericson, Real-Time Collision Detection, §5.1.5).
Eigen::Vector3d ClosestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const double denom = 1 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

double DistanceToMesh(const TriangleMesh& mesh, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>().transpose();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>().transpose();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>().transpose();
    best = std::min(best, (ClosestPointOnTriangle(p, a, b, c) - p).norm());
  }
  return best;
}

TEST(RasterizerTest, FrontoParallelPlaneWithEdgesOnPixelCentres) {
  // x ∈ [−0.1240234375, 0.2509765625], y ∈ [−0.0615234375, 0.1259765625] at Z = 1 projects
  // exactly to u ∈ [256.5, 448.5], v ∈ [208.5, 304.5]: edges through the centres of columns 256
  // and 448 and rows 208 and 304. Top-left rule: the left column and top row are in, the right
  // column and bottom row are out. The shared diagonal passes through pixel centres (slope 1/2).
  const CameraIntrinsics camera = DyadicCamera();
  for (const bool reversed : {false, true}) {
    TriangleMesh quad = Quad(-0.1240234375, 0.2509765625, -0.0615234375, 0.1259765625);
    if (reversed) quad.faces.col(1).swap(quad.faces.col(2));
    Rasterizer rasterizer = MakeRasterizer(camera);
    ASSERT_TRUE(rasterizer.Draw(quad, Translation(0, 0, 1), 7, cv::Vec3b(200, 100, 50)).ok());
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        const bool expected = u >= 256 && u < 448 && v >= 208 && v < 304;
        const float depth = rasterizer.depth().at<float>(v, u);
        ASSERT_EQ(depth > 0, expected) << "pixel (" << u << ", " << v << ") reversed=" << reversed;
        if (expected) {
          ASSERT_EQ(depth, 1.0f);
          ASSERT_EQ(rasterizer.labels().at<int>(v, u), 7);
        } else {
          ASSERT_EQ(rasterizer.labels().at<int>(v, u), 0);
        }
      }
    }
  }
}

TEST(RasterizerTest, SharedEdgePixelsBelongToExactlyOneTriangle) {
  const CameraIntrinsics camera = DyadicCamera();
  const TriangleMesh quad = Quad(-0.1240234375, 0.2509765625, -0.0615234375, 0.1259765625);
  std::array<cv::Mat, 2> coverage;
  for (int f = 0; f < 2; ++f) {
    TriangleMesh single;
    single.vertices = quad.vertices;
    single.faces = quad.faces.row(f);
    Rasterizer rasterizer = MakeRasterizer(camera);
    ASSERT_TRUE(rasterizer.Draw(single, Translation(0, 0, 1), 1, cv::Vec3b(255, 255, 255)).ok());
    coverage[static_cast<std::size_t>(f)] = rasterizer.depth() > 0;
  }
  EXPECT_EQ(cv::countNonZero(coverage[0] & coverage[1]), 0);
  EXPECT_EQ(cv::countNonZero(coverage[0] | coverage[1]), 192 * 96);
}

TEST(RasterizerTest, FrontoParallelPlaneMatchesTheProjectedRectangle) {
  const CameraIntrinsics camera = YcbCamera();
  const double z = 0.8;
  const TriangleMesh quad = Quad(-0.1, 0.07, -0.05, 0.09);
  Rasterizer rasterizer = MakeRasterizer(camera);
  ASSERT_TRUE(rasterizer.Draw(quad, Translation(0, 0, z), 1, cv::Vec3b(255, 255, 255)).ok());
  // The analytic rectangle from the float vertices.
  const double u0 = camera.fx * quad.vertices(0, 0) / z + camera.cx,
               u1 = camera.fx * quad.vertices(1, 0) / z + camera.cx;
  const double v0 = camera.fy * quad.vertices(0, 1) / z + camera.cy,
               v1 = camera.fy * quad.vertices(2, 1) / z + camera.cy;
  int covered = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      // No centre lies on this rectangle's border, so the expected set is unambiguous.
      const Eigen::Vector2d c = PixelCentre(u, v);
      ASSERT_GT(std::min({std::abs(c.x() - u0), std::abs(c.x() - u1), std::abs(c.y() - v0), std::abs(c.y() - v1)}),
                1e-6);
      const bool expected = c.x() > u0 && c.x() < u1 && c.y() > v0 && c.y() < v1;
      const float depth = rasterizer.depth().at<float>(v, u);
      ASSERT_EQ(depth > 0, expected) << "pixel (" << u << ", " << v << ")";
      if (expected) {
        // The exact depth is 0.8; float storage alone rounds by ≤ 3e-8 m.
        ASSERT_NEAR(depth, z, 1e-5);
        ++covered;
      }
    }
  }
  EXPECT_GT(covered, 30000);
}

TEST(RasterizerTest, TiltedPlaneDepthIsTheRayPlaneIntersection) {
  const CameraIntrinsics camera = YcbCamera();
  const TriangleMesh quad = Quad(-0.12, 0.1, -0.09, 0.11);
  Rigid3d pose;
  pose.rotation = Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, 0.3, 0).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.02, -0.01, 0.9);
  Rasterizer rasterizer = MakeRasterizer(camera);
  ASSERT_TRUE(rasterizer.Draw(quad, pose, 1, cv::Vec3b(255, 255, 255)).ok());
  const Eigen::Vector3d normal = pose.rotation.col(2);
  const double offset = normal.dot(pose.translation);
  std::vector<Eigen::Vector2d> polygon;
  polygon.reserve(4);
  for (int i = 0; i < 4; ++i) {
    polygon.push_back(Project(camera, pose * Eigen::Vector3d(quad.vertices.row(i).cast<double>().transpose())));
  }
  int covered = 0, ambiguous = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const double distance = SignedDistanceToConvexPolygon(polygon, PixelCentre(u, v));
      const float depth = rasterizer.depth().at<float>(v, u);
      if (std::abs(distance) < 1e-6) {
        ++ambiguous;
        continue;
      }
      ASSERT_EQ(depth > 0, distance > 0) << "pixel (" << u << ", " << v << ")";
      if (depth > 0) {
        const Eigen::Vector3d ray = PixelRay(camera, u, v);
        max_error = std::max(max_error, std::abs(depth - offset / normal.dot(ray)));
        ++covered;
      }
    }
  }
  EXPECT_LT(max_error, 1e-5);
  EXPECT_GT(covered, 20000);
  EXPECT_LT(ambiguous, 5);
}

TEST(RasterizerTest, NearestSurfaceWinsWhateverTheDrawOrder) {
  const CameraIntrinsics camera = YcbCamera();
  const TriangleMesh box = synth::MakeBox(0.1, 0.08, 0.06);
  Rigid3d near_pose = Translation(-0.01, 0.0, 0.6), far_pose = Translation(0.03, 0.02, 0.8);
  near_pose.rotation = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  far_pose.rotation = Eigen::AngleAxisd(-0.7, Eigen::Vector3d(1, 0.5, 0.3).normalized()).toRotationMatrix();
  std::array<cv::Mat, 2> alone;
  for (int i = 0; i < 2; ++i) {
    alone[static_cast<std::size_t>(i)] = RenderDepth(box, i == 0 ? near_pose : far_pose, camera).value();
  }
  Rasterizer near_first = MakeRasterizer(camera), far_first = MakeRasterizer(camera);
  ASSERT_TRUE(near_first.Draw(box, near_pose, 1, cv::Vec3b(255, 0, 0)).ok());
  ASSERT_TRUE(near_first.Draw(box, far_pose, 2, cv::Vec3b(0, 255, 0)).ok());
  ASSERT_TRUE(far_first.Draw(box, far_pose, 2, cv::Vec3b(0, 255, 0)).ok());
  ASSERT_TRUE(far_first.Draw(box, near_pose, 1, cv::Vec3b(255, 0, 0)).ok());
  int overlap = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const float a = alone[0].at<float>(v, u), b = alone[1].at<float>(v, u);
      const int expected_label = a > 0 && (b == 0 || a < b) ? 1 : (b > 0 ? 2 : 0);
      const float expected_depth = expected_label == 1 ? a : (expected_label == 2 ? b : 0.0f);
      overlap += a > 0 && b > 0 ? 1 : 0;
      ASSERT_EQ(near_first.labels().at<int>(v, u), expected_label);
      ASSERT_EQ(near_first.depth().at<float>(v, u), expected_depth);
    }
  }
  EXPECT_GT(overlap, 1000);
  EXPECT_EQ(cv::countNonZero(near_first.labels() != far_first.labels()), 0);
  EXPECT_EQ(cv::countNonZero(near_first.depth() != far_first.depth()), 0);
  cv::Mat rgb_difference;
  cv::absdiff(near_first.rgb(), far_first.rgb(), rgb_difference);
  EXPECT_EQ(cv::countNonZero(rgb_difference.reshape(1)), 0);
}

// geometry::BackProject keeps the reference convention (pixel (u, v) ↔ (u, v)), the renderer
// samples (u + 0.5, v + 0.5): a back-projected point is off the surface by exactly half a pixel,
// (0.5·Z/fx, 0.5·Z/fy, 0) in the camera frame. Adding that shift back must land on the mesh;
// without it the error is the documented half-pixel mismatch (~0.25–0.5 mm here).
TEST(RasterizerTest, BackProjectedDepthLiesOnTheMeshSurface) {
  const CameraIntrinsics camera = YcbCamera();
  const std::vector<TriangleMesh> meshes = {synth::MakeBox(0.1, 0.07, 0.035), synth::MakeCylinder(0.04, 0.1, 16),
                                            synth::MakeLBlock(0.12, 0.08, 0.04, 0.05),
                                            synth::MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025)};
  std::mt19937_64 rng(11);
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    for (int trial = 0; trial < 4; ++trial) {
      const Rigid3d pose = RandomPose(rng, 0.5, 1.0);
      const cv::Mat depth = RenderDepth(meshes[m], pose, camera).value();
      const cv::Mat xyz = geometry::BackProject(depth, camera).value();
      const Rigid3d obj_from_cam = pose.Inverse();
      double max_distance = 0, max_unshifted = 0;
      int checked = 0;
      // Every second pixel in each direction keeps the test fast; all pixels behave the same.
      for (int v = 0; v < camera.height; v += 2) {
        for (int u = 0; u < camera.width; u += 2) {
          if (depth.at<float>(v, u) == 0) continue;
          const cv::Vec3f& p = xyz.at<cv::Vec3f>(v, u);
          const Eigen::Vector3d reference(p[0], p[1], p[2]);
          const Eigen::Vector3d half_pixel(0.5 * p[2] / camera.fx, 0.5 * p[2] / camera.fy, 0);
          max_distance = std::max(max_distance, DistanceToMesh(meshes[m], obj_from_cam * (reference + half_pixel)));
          max_unshifted = std::max(max_unshifted, DistanceToMesh(meshes[m], obj_from_cam * reference));
          ++checked;
        }
      }
      EXPECT_GT(checked, 500) << "mesh " << m;
      // Float depth and float back-projection round by ~1e-7 m at 1 m.
      EXPECT_LT(max_distance, 1e-5) << "mesh " << m << " trial " << trial;
      // The mismatch itself: at most the half-pixel offset's length (√2·0.5·Z/f, Z ≤ ~1.1 m).
      EXPECT_GT(max_unshifted, 1e-5) << "mesh " << m << " trial " << trial;
      EXPECT_LT(max_unshifted, 0.5 * std::sqrt(2.0) * 1.1 / camera.fx) << "mesh " << m << " trial " << trial;
    }
  }
}

TEST(RasterizerTest, ClosedConvexMeshesHaveNoCracks) {
  const CameraIntrinsics camera = YcbCamera();
  const std::vector<TriangleMesh> meshes = {synth::MakeBox(0.1, 0.07, 0.035),
                                            synth::MakeBox(0.1, 0.07, 0.035, 0.01),
                                            synth::MakeCylinder(0.04, 0.1, 24, 0.015)};
  std::mt19937_64 rng(5);
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    for (int trial = 0; trial < 60; ++trial) {
      const Rigid3d pose = RandomPose(rng, 0.4, 1.2);
      const cv::Mat depth = RenderDepth(meshes[m], pose, camera).value();
      std::vector<Eigen::Vector2d> projected;
      for (Eigen::Index i = 0; i < meshes[m].vertices.rows(); ++i) {
        projected.push_back(
            Project(camera, pose * Eigen::Vector3d(meshes[m].vertices.row(i).cast<double>().transpose())));
      }
      const std::vector<Eigen::Vector2d> hull = ConvexHull(projected);
      // The silhouette of a convex solid is the hull of its projected vertices: every centre
      // inside it (beyond a 1e-6 px rounding band) must be covered, every one outside empty.
      // Only the hull's bounding box (plus a pixel) can be covered; everything else must be empty.
      double u_lo = camera.width, u_hi = -1, v_lo = camera.height, v_hi = -1;
      for (const Eigen::Vector2d& p : hull) {
        u_lo = std::min(u_lo, p.x());
        u_hi = std::max(u_hi, p.x());
        v_lo = std::min(v_lo, p.y());
        v_hi = std::max(v_hi, p.y());
      }
      const cv::Rect box(cv::Point(std::max(0, static_cast<int>(u_lo) - 1), std::max(0, static_cast<int>(v_lo) - 1)),
                         cv::Point(std::min(camera.width, static_cast<int>(u_hi) + 2),
                                   std::min(camera.height, static_cast<int>(v_hi) + 2)));
      ASSERT_EQ(cv::countNonZero(depth(box)), cv::countNonZero(depth));
      int holes = 0, spill = 0;
      for (int v = box.y; v < box.y + box.height; ++v) {
        for (int u = box.x; u < box.x + box.width; ++u) {
          const double distance = SignedDistanceToConvexPolygon(hull, PixelCentre(u, v));
          const bool covered = depth.at<float>(v, u) > 0;
          holes += distance > 1e-6 && !covered ? 1 : 0;
          spill += distance < -1e-6 && covered ? 1 : 0;
        }
      }
      ASSERT_EQ(holes, 0) << "mesh " << m << " trial " << trial;
      ASSERT_EQ(spill, 0) << "mesh " << m << " trial " << trial;
    }
  }
}

TEST(RasterizerTest, NonConvexMeshesHaveNoIsolatedHoles) {
  // A crack shows up as an empty pixel whose four neighbours are all covered.
  const CameraIntrinsics camera = YcbCamera();
  const std::vector<TriangleMesh> meshes = {synth::MakeLBlock(0.12, 0.08, 0.04, 0.05, 0.01),
                                            synth::MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025, 0.01)};
  std::mt19937_64 rng(6);
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    for (int trial = 0; trial < 40; ++trial) {
      const cv::Mat depth = RenderDepth(meshes[m], RandomPose(rng, 0.4, 1.2), camera).value();
      int isolated = 0;
      for (int v = 1; v + 1 < camera.height; ++v) {
        for (int u = 1; u + 1 < camera.width; ++u) {
          if (depth.at<float>(v, u) > 0) continue;
          isolated += depth.at<float>(v - 1, u) > 0 && depth.at<float>(v + 1, u) > 0 && depth.at<float>(v, u - 1) > 0 &&
                              depth.at<float>(v, u + 1) > 0
                          ? 1
                          : 0;
        }
      }
      ASSERT_EQ(isolated, 0) << "mesh " << m << " trial " << trial;
    }
  }
}

TEST(RasterizerTest, GeometryBehindTheCameraIsClipped) {
  // A floor y = 0.3 m from 2 m behind the camera to 6 m in front: without clipping, the corners
  // behind the camera would project mirrored and smear the image.
  const CameraIntrinsics camera = YcbCamera();
  TriangleMesh floor;
  floor.vertices.resize(4, 3);
  floor.vertices << -3, 0.3, -2, 3, 0.3, -2, 3, 0.3, 6, -3, 0.3, 6;
  floor.faces.resize(2, 3);
  floor.faces << 0, 1, 2, 0, 2, 3;
  Rasterizer rasterizer = MakeRasterizer(camera);
  ASSERT_TRUE(rasterizer.Draw(floor, Rigid3d(), 1, cv::Vec3b(255, 255, 255)).ok());
  int covered = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const float depth = rasterizer.depth().at<float>(v, u);
      const Eigen::Vector3d ray = PixelRay(camera, u, v);
      const double z = ray.y() > 0 ? 0.3 / ray.y() : std::numeric_limits<double>::infinity();
      const double x = ray.x() * z;
      // Away from the far edge (z = 6) and the side edges (|x| = 3): unambiguous.
      if (std::abs(z - 6) < 1e-3 || std::abs(std::abs(x) - 3) < 1e-3) continue;
      const bool expected = z < 6 && std::abs(x) < 3;
      ASSERT_EQ(depth > 0, expected) << "pixel (" << u << ", " << v << ")";
      if (expected) {
        max_error = std::max(max_error, std::abs(depth - z) / z);
        ++covered;
      }
    }
  }
  EXPECT_GT(covered, 10000);
  EXPECT_LT(max_error, 1e-6);

  TriangleMesh behind = floor;
  behind.vertices.col(2).array() -= 10;
  Rasterizer empty = MakeRasterizer(camera);
  ASSERT_TRUE(empty.Draw(behind, Rigid3d(), 1, cv::Vec3b(255, 255, 255)).ok());
  EXPECT_EQ(cv::countNonZero(empty.depth()), 0);
}

TEST(RasterizerTest, TriangleCrossingTheNearPlaneKeepsItsFrontPart) {
  // A wall x = 0.01 from Z = −0.5 to Z = 2: after clipping at Z = near only the part in front
  // remains; its depth is still the analytic ray–plane intersection.
  const CameraIntrinsics camera = YcbCamera();
  TriangleMesh wall;
  wall.vertices.resize(3, 3);
  wall.vertices << 0.01, -0.2, -0.5, 0.01, 0.2, -0.5, 0.01, 0.0, 2.0;
  wall.faces.resize(1, 3);
  wall.faces << 0, 1, 2;
  RasterizerOptions options;
  options.near_m = 0.05;
  Rasterizer rasterizer = MakeRasterizer(camera, options);
  ASSERT_TRUE(rasterizer.Draw(wall, Rigid3d(), 1, cv::Vec3b(255, 255, 255)).ok());
  int covered = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const float depth = rasterizer.depth().at<float>(v, u);
      if (depth == 0) continue;
      ++covered;
      ASSERT_GE(depth, options.near_m);
      const double z = 0.01 / PixelRay(camera, u, v).x();
      ASSERT_NEAR(depth, z, 1e-6 * z);
    }
  }
  EXPECT_GT(covered, 100);
}

TEST(RasterizerTest, ShadingIsDeterministicLambert) {
  const CameraIntrinsics camera = DyadicCamera();
  const TriangleMesh quad = Quad(-0.125, 0.25, -0.0625, 0.125);
  Rasterizer a = MakeRasterizer(camera), b = MakeRasterizer(camera);
  ASSERT_TRUE(a.Draw(quad, Translation(0, 0, 1), 1, cv::Vec3b(200, 100, 50)).ok());
  ASSERT_TRUE(b.Draw(quad, Translation(0, 0, 1), 1, cv::Vec3b(200, 100, 50)).ok());
  cv::Mat difference;
  cv::absdiff(a.rgb(), b.rgb(), difference);
  EXPECT_EQ(cv::countNonZero(difference.reshape(1)), 0);
  // Normal toward the camera (0, 0, −1); light (−0.3, −0.5, −1)/|·|: n·l = 1/√1.34;
  // intensity = 0.3 + 0.7·n·l = 0.90470.
  const double intensity = 0.3 + 0.7 / std::sqrt(1.34);
  EXPECT_EQ(a.rgb().at<cv::Vec3b>(250, 300), cv::Vec3b(static_cast<uchar>(std::lround(200 * intensity)),
                                                       static_cast<uchar>(std::lround(100 * intensity)),
                                                       static_cast<uchar>(std::lround(50 * intensity))));
  EXPECT_EQ(a.rgb().at<cv::Vec3b>(10, 10), cv::Vec3b(0, 0, 0));
  a.Clear();
  EXPECT_EQ(cv::countNonZero(a.depth()), 0);
  EXPECT_EQ(cv::countNonZero(a.labels()), 0);
}

TEST(RasterizerTest, BackFaceCullingDoesNotChangeAClosedMesh) {
  const CameraIntrinsics camera = YcbCamera();
  const TriangleMesh cylinder = synth::MakeCylinder(0.04, 0.1, 24, 0.02);
  RasterizerOptions culling;
  culling.cull_back_faces = true;
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 10; ++trial) {
    const Rigid3d pose = RandomPose(rng, 0.5, 1.0);
    Rasterizer two_sided = MakeRasterizer(camera), culled = MakeRasterizer(camera, culling);
    ASSERT_TRUE(two_sided.Draw(cylinder, pose, 1, cv::Vec3b(255, 255, 255)).ok());
    ASSERT_TRUE(culled.Draw(cylinder, pose, 1, cv::Vec3b(255, 255, 255)).ok());
    EXPECT_EQ(cv::countNonZero(two_sided.depth() != culled.depth()), 0);
  }
}

TEST(RasterizerTest, RejectsInvalidInput) {
  CameraIntrinsics camera = YcbCamera();
  camera.width = 0;
  EXPECT_EQ(Rasterizer::Create(camera).status().code(), util::StatusCode::kInvalidArgument);
  camera = YcbCamera();
  camera.fx = 0;
  EXPECT_EQ(Rasterizer::Create(camera).status().code(), util::StatusCode::kInvalidArgument);
  RasterizerOptions options;
  options.near_m = 0;
  EXPECT_EQ(Rasterizer::Create(YcbCamera(), options).status().code(), util::StatusCode::kInvalidArgument);
  options = {};
  options.ambient = 1.5;
  EXPECT_EQ(Rasterizer::Create(YcbCamera(), options).status().code(), util::StatusCode::kInvalidArgument);
  options = {};
  options.light_direction = Eigen::Vector3d::Zero();
  EXPECT_EQ(Rasterizer::Create(YcbCamera(), options).status().code(), util::StatusCode::kInvalidArgument);

  Rasterizer rasterizer = MakeRasterizer(YcbCamera());
  TriangleMesh broken = synth::MakeBox(0.1, 0.1, 0.1);
  broken.faces(0, 0) = 100;
  EXPECT_EQ(rasterizer.Draw(broken, Translation(0, 0, 1), 1, cv::Vec3b(1, 2, 3)).code(),
            util::StatusCode::kInvalidArgument);
  EXPECT_EQ(cv::countNonZero(rasterizer.depth()), 0);
}

}  // namespace
}  // namespace posevote::render
