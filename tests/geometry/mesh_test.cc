// Procedural meshes (synth/shapes.h), model statistics and surface sampling (geometry/mesh.h).
#include "posevote/geometry/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <vector>
#include <utility>

#include "posevote/synth/shapes.h"

namespace posevote::geometry {
namespace {

using synth::MakeBox;
using synth::MakeBoxWithHandle;
using synth::MakeCylinder;
using synth::MakeLBlock;

// Every directed edge appears exactly once and its reverse exactly once: a closed, consistently
// oriented 2-manifold (no holes, no T-junctions, no flipped face).
void ExpectClosedAndOriented(const TriangleMesh& mesh) {
  ASSERT_TRUE(ValidateMesh(mesh).ok());
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) ++directed[{mesh.faces(f, k), mesh.faces(f, (k + 1) % 3)}];
  }
  for (const auto& [edge, count] : directed) {
    EXPECT_EQ(count, 1) << "edge " << edge.first << "-" << edge.second << " is used twice in one direction";
    const auto reverse = directed.find({edge.second, edge.first});
    EXPECT_TRUE(reverse != directed.end()) << "edge " << edge.first << "-" << edge.second << " is a border";
  }
}

// The polygon prism of MakeCylinder: ½·s·r²·sin(2π/s)·h and its area.
double PrismVolume(double r, double h, int s) { return 0.5 * s * r * r * std::sin(2 * std::numbers::pi / s) * h; }
double PrismArea(double r, double h, int s) {
  return s * r * r * std::sin(2 * std::numbers::pi / s) + s * 2 * r * std::sin(std::numbers::pi / s) * h;
}

TEST(MeshTest, BoxIsClosedWithOutwardNormals) {
  // Dyadic sizes: every coordinate is exact in float, so volume, area and diameter are exact.
  const TriangleMesh box = MakeBox(0.5, 0.25, 0.125);
  EXPECT_EQ(box.vertices.rows(), 8);
  EXPECT_EQ(box.faces.rows(), 12);
  ExpectClosedAndOriented(box);
  EXPECT_EQ(SignedVolume(box), 0.5 * 0.25 * 0.125);
  EXPECT_EQ(SurfaceArea(box), 2 * (0.5 * 0.25 + 0.5 * 0.125 + 0.25 * 0.125));
}

TEST(MeshTest, BoxStatisticsAreExact) {
  const TriangleMesh box = MakeBox(0.5, 0.25, 0.125);
  const ModelInfo info = ComputeModelInfo(box.vertices);
  const double diagonal = std::sqrt(0.5 * 0.5 + 0.25 * 0.25 + 0.125 * 0.125);
  EXPECT_EQ(info.diameter, diagonal);
  EXPECT_EQ(info.radius, diagonal / 2);
  EXPECT_EQ(info.center, Eigen::Vector3d::Zero());
  EXPECT_EQ(info.bbox_min, Eigen::Vector3d(-0.25, -0.125, -0.0625));
  EXPECT_EQ(info.bbox_max, Eigen::Vector3d(0.25, 0.125, 0.0625));
}

TEST(MeshTest, SubdividedBoxKeepsShapeAndIsWatertight) {
  const TriangleMesh box = MakeBox(0.1, 0.07, 0.035, 0.01);
  ExpectClosedAndOriented(box);
  // Lattice 11 × 8 × 5 (0.07/0.01 and 0.035/0.01 round up): the surface vertices of that grid.
  EXPECT_EQ(box.vertices.rows(), 11 * 8 * 5 - 9 * 6 * 3);
  // Float vertex coordinates carry a relative rounding of 2^-24 ≈ 6e-8.
  EXPECT_NEAR(SignedVolume(box), 0.1 * 0.07 * 0.035, 1e-6 * 0.1 * 0.07 * 0.035);
  EXPECT_NEAR(SurfaceArea(box), 2 * (0.1 * 0.07 + 0.1 * 0.035 + 0.07 * 0.035), 1e-6);
  EXPECT_NEAR(ComputeModelInfo(box.vertices).diameter, std::sqrt(0.1 * 0.1 + 0.07 * 0.07 + 0.035 * 0.035), 1e-7);
}

TEST(MeshTest, CylinderVolumeAndArea) {
  for (const double max_edge : {0.0, 0.01}) {
    const TriangleMesh cylinder = MakeCylinder(0.035, 0.11, 32, max_edge);
    ExpectClosedAndOriented(cylinder);
    // Relative 1e-6: float coordinates (6e-8 relative) summed over a few hundred faces.
    EXPECT_NEAR(SignedVolume(cylinder), PrismVolume(0.035, 0.11, 32), 1e-6 * PrismVolume(0.035, 0.11, 32));
    EXPECT_NEAR(SurfaceArea(cylinder), PrismArea(0.035, 0.11, 32), 1e-6 * PrismArea(0.035, 0.11, 32));
    // Even segment count: antipodal rim vertices exist, so the vertex diameter is the true one.
    EXPECT_NEAR(Diameter(cylinder.vertices), std::sqrt(0.07 * 0.07 + 0.11 * 0.11), 1e-7);
    // The inscribed polygon converges to the circle: within 1 % for 32 segments.
    const double circle_volume = std::numbers::pi * 0.035 * 0.035 * 0.11;
    EXPECT_NEAR(SignedVolume(cylinder), circle_volume, 0.01 * circle_volume);
  }
  const TriangleMesh coarse = MakeCylinder(1.0, 2.0, 3);
  EXPECT_EQ(coarse.vertices.rows(), 3 * 2 + 2);
  EXPECT_EQ(coarse.faces.rows(), 3 * 2 + 3 * 2);
}

TEST(MeshTest, CompositesAreClosedCentredAndHaveTheRightVolume) {
  const TriangleMesh l_block = MakeLBlock(0.12, 0.08, 0.04, 0.05, 0.01);
  ExpectClosedAndOriented(l_block);
  const double l_volume = (0.12 * 0.04 + (0.08 - 0.04) * 0.04) * 0.05;
  EXPECT_NEAR(SignedVolume(l_block), l_volume, 1e-6 * l_volume);
  const ModelInfo l_info = ComputeModelInfo(l_block.vertices);
  EXPECT_LT(l_info.center.norm(), 1e-8);
  EXPECT_NEAR(l_info.diameter, std::sqrt(0.12 * 0.12 + 0.08 * 0.08 + 0.05 * 0.05), 1e-7);

  const TriangleMesh handle_box = MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025, 0.01);
  ExpectClosedAndOriented(handle_box);
  const double h_volume = 0.09 * 0.06 * 0.05 + 0.03 * 0.02 * 0.025;
  EXPECT_NEAR(SignedVolume(handle_box), h_volume, 1e-6 * h_volume);
  EXPECT_LT(ComputeModelInfo(handle_box.vertices).center.norm(), 1e-8);
  // Without subdivision as well.
  ExpectClosedAndOriented(MakeLBlock(0.12, 0.08, 0.04, 0.05));
  ExpectClosedAndOriented(MakeBoxWithHandle(0.09, 0.06, 0.05, 0.03, 0.02, 0.025));
}

TEST(MeshTest, InvertedWindingGivesNegativeVolume) {
  TriangleMesh box = MakeBox(0.5, 0.25, 0.125);
  box.faces.col(1).swap(box.faces.col(2));
  EXPECT_EQ(SignedVolume(box), -0.5 * 0.25 * 0.125);
}

TEST(MeshTest, FaceNormalsPointAwayFromTheCentreOfAConvexMesh) {
  const TriangleMesh cylinder = MakeCylinder(0.05, 0.1, 16, 0.02);
  const Points3d normals = FaceNormals(cylinder);
  for (Eigen::Index f = 0; f < cylinder.faces.rows(); ++f) {
    const Eigen::RowVector3d centroid = (cylinder.vertices.row(cylinder.faces(f, 0)).cast<double>() +
                                         cylinder.vertices.row(cylinder.faces(f, 1)).cast<double>() +
                                         cylinder.vertices.row(cylinder.faces(f, 2)).cast<double>()) /
                                        3;
    EXPECT_NEAR(normals.row(f).norm(), 1.0, 1e-12);
    EXPECT_GT(normals.row(f).dot(centroid), 0) << "face " << f;
  }
}

TEST(MeshTest, TransformMergeAndWeld) {
  const TriangleMesh box = MakeBox(0.5, 0.25, 0.125);
  Rigid3d pose;
  pose.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.1, -0.2, 0.3);
  const TriangleMesh moved = TransformMesh(box, pose);
  EXPECT_NEAR(SignedVolume(moved), SignedVolume(box), 1e-8);
  EXPECT_NEAR(ComputeModelInfo(moved.vertices).diameter, ComputeModelInfo(box.vertices).diameter, 1e-7);

  const TriangleMesh twice = MergeMeshes(box, box);
  EXPECT_EQ(twice.vertices.rows(), 16);
  EXPECT_EQ(twice.faces.rows(), 24);
  EXPECT_EQ(twice.faces.maxCoeff(), 15);
  EXPECT_EQ(SignedVolume(twice), 2 * SignedVolume(box));
  const TriangleMesh welded = WeldVertices(twice);
  EXPECT_EQ(welded.vertices.rows(), 8);
  EXPECT_EQ(welded.faces.rows(), 24);
}

TEST(MeshTest, ValidateMeshRejectsBadIndices) {
  TriangleMesh box = MakeBox(0.5, 0.25, 0.125);
  EXPECT_TRUE(ValidateMesh(box).ok());
  box.faces(3, 1) = 8;
  EXPECT_EQ(ValidateMesh(box).code(), util::StatusCode::kInvalidArgument);
  box.faces(3, 1) = -1;
  EXPECT_EQ(ValidateMesh(box).code(), util::StatusCode::kInvalidArgument);
}

TEST(MeshTest, SurfaceSamplesLieOnTheSurfaceAndAreAreaWeighted) {
  const double sx = 0.4, sy = 0.2, sz = 0.1;
  const TriangleMesh box = MakeBox(sx, sy, sz);
  const int n = 40000;
  const util::Result<Points3f> samples = SampleSurface(box, n, 7);
  ASSERT_TRUE(samples.ok());
  ASSERT_EQ(samples->rows(), n);
  std::array<int, 3> on_face_pair{};
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Array3d q = samples->row(i).cast<double>().transpose().array().abs() / Eigen::Array3d(sx, sy, sz) * 2;
    int axis = 0;
    const double m = q.maxCoeff(&axis);
    // On the surface: the largest normalised coordinate is 1 (float rounding, 1e-6).
    ASSERT_NEAR(m, 1.0, 1e-6) << "sample " << i;
    ++on_face_pair[static_cast<std::size_t>(axis)];
  }
  // Face pair normal to x has area 2·sy·sz, etc. Binomial standard deviation √(n p (1−p)) ≤ 100;
  // 5 σ bounds.
  const double area = 2 * (sy * sz + sx * sz + sx * sy);
  const std::array<double, 3> expected = {2 * sy * sz / area * n, 2 * sx * sz / area * n, 2 * sx * sy / area * n};
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(on_face_pair[a], expected[a], 500) << "axis " << a;
}

TEST(MeshTest, SurfaceSamplingIsDeterministic) {
  const TriangleMesh mesh = MakeLBlock(0.12, 0.08, 0.04, 0.05, 0.01);
  const Points3f a = SampleSurface(mesh, 500, 42).value();
  const Points3f b = SampleSurface(mesh, 500, 42).value();
  const Points3f c = SampleSurface(mesh, 500, 43).value();
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_EQ(SampleSurface(mesh, -1, 0).status().code(), util::StatusCode::kInvalidArgument);
  TriangleMesh flat;
  flat.vertices = Points3f::Zero(3, 3);
  flat.faces.resize(1, 3);
  flat.faces << 0, 1, 2;
  EXPECT_EQ(SampleSurface(flat, 10, 0).status().code(), util::StatusCode::kDegenerate);
}

// The pruned Diameter against the plain O(V²) loop: the same value, bit for bit, on an
// elongated cloud, a flat one, a cloud with an outlier and points on a sphere (no pruning).
TEST(MeshTest, DiameterIsThePairwiseMaximum) {
  std::mt19937 rng(7);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  const auto brute_force = [](const Points3f& p) {
    double best = 0;
    for (Eigen::Index i = 0; i < p.rows(); ++i) {
      for (Eigen::Index j = i + 1; j < p.rows(); ++j) {
        best = std::max(best, (p.row(i).cast<double>() - p.row(j).cast<double>()).squaredNorm());
      }
    }
    return std::sqrt(best);
  };
  for (const Eigen::Vector3f& scale : {Eigen::Vector3f(0.3f, 0.02f, 0.01f), Eigen::Vector3f(0.1f, 0.1f, 0.0f),
                                      Eigen::Vector3f(0.05f, 0.04f, 0.03f)}) {
    Points3f cloud(600, 3);
    for (Eigen::Index i = 0; i < cloud.rows(); ++i) {
      for (int k = 0; k < 3; ++k) cloud(i, k) = scale[k] * normal(rng) + 0.2f;  // off the origin
    }
    EXPECT_EQ(Diameter(cloud), brute_force(cloud)) << scale.transpose();
    cloud.row(17) << 1.0f, -2.0f, 0.5f;  // an outlier far from the rest
    EXPECT_EQ(Diameter(cloud), brute_force(cloud)) << scale.transpose();
  }
  Points3f sphere(400, 3);
  for (Eigen::Index i = 0; i < sphere.rows(); ++i) {
    const Eigen::Vector3f d(normal(rng), normal(rng), normal(rng));
    sphere.row(i) = 0.1f * d.normalized().transpose();
  }
  EXPECT_EQ(Diameter(sphere), brute_force(sphere));
  EXPECT_EQ(Diameter(Points3f(0, 3)), 0.0);
  EXPECT_EQ(Diameter(Points3f::Ones(1, 3)), 0.0);
}

// SplitLongEdges (the models_eval resampling) on a 100 × 50 × 10 mm box of 12 triangles, whose
// vertices (its corners) are anything but uniform over the surface. Checked independently of the
// splitting: the mesh is closed and oriented with the same area and volume, every vertex lies
// on the box's surface, no edge is longer than the limit, and the vertex density (vertices per
// area, a vertex on a box edge or corner shared among its box faces) of the six faces agrees.
TEST(MeshTest, SplitLongEdgesSpreadsVerticesUniformlyOverTheSurface) {
  const Eigen::Vector3d half(0.05, 0.025, 0.005);
  const TriangleMesh box = MakeBox(2 * half.x(), 2 * half.y(), 2 * half.z());
  const double max_edge = 0.005;
  const TriangleMesh refined = SplitLongEdges(box, max_edge);
  ExpectClosedAndOriented(refined);
  // Relative 1e-6: float vertex coordinates (6e-8 relative) summed over a few thousand faces.
  EXPECT_NEAR(SurfaceArea(refined), SurfaceArea(box), 1e-6 * SurfaceArea(box));
  EXPECT_NEAR(SignedVolume(refined), SignedVolume(box), 1e-6 * SignedVolume(box));
  ASSERT_GT(refined.vertices.rows(), 8);
  EXPECT_EQ(refined.vertices.topRows(8), box.vertices);  // the original vertices first, unchanged
  const auto face_densities = [&](const TriangleMesh& mesh) {
    // Box face (axis a, side s) of a vertex: |x_a| = half_a; weight 1 / (box faces it is on).
    std::array<double, 6> count{};
    for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
      const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
      std::vector<int> on;
      for (int a = 0; a < 3; ++a) {
        if (std::abs(std::abs(p[a]) - half[a]) < 1e-7) on.push_back(2 * a + (p[a] > 0 ? 1 : 0));
      }
      EXPECT_FALSE(on.empty()) << "vertex " << v << " (" << p.transpose() << ") is not on the box's surface";
      for (const int f : on) count[static_cast<std::size_t>(f)] += 1.0 / static_cast<double>(on.size());
    }
    std::array<double, 6> density{};
    for (int f = 0; f < 6; ++f) {
      const int a = f / 2;
      const double area = 4 * half[(a + 1) % 3] * half[(a + 2) % 3];
      density[static_cast<std::size_t>(f)] = count[static_cast<std::size_t>(f)] / area;
    }
    return density;
  };
  const auto spread = [](const std::array<double, 6>& d) {
    return *std::max_element(d.begin(), d.end()) / *std::min_element(d.begin(), d.end());
  };
  // A split edge halves until it is at most max_edge, so its pieces end in (max_edge / 2,
  // max_edge]: the density may differ by up to 2 along each of two directions. Here it does by
  // 1.84 (the 10 mm faces hold 3 rows of vertices across, their borders shared with the others).
  // The corners alone differ by the ratio of the face areas, 10.
  const std::array<double, 6> refined_density = face_densities(refined);
  EXPECT_LT(spread(refined_density), 2.0) << "vertices per mm² on the faces −x, +x, −y, +y, −z, +z: "
                                          << refined_density[0] * 1e-6 << " " << refined_density[1] * 1e-6 << " "
                                          << refined_density[2] * 1e-6 << " " << refined_density[3] * 1e-6 << " "
                                          << refined_density[4] * 1e-6 << " " << refined_density[5] * 1e-6;
  EXPECT_GT(spread(face_densities(box)), 5.0);
  for (Eigen::Index f = 0; f < refined.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const double edge =
          (refined.vertices.row(refined.faces(f, k)) - refined.vertices.row(refined.faces(f, (k + 1) % 3))).norm();
      EXPECT_LE(edge, max_edge * (1 + 1e-6)) << "face " << f;
    }
  }
  // A mesh already finer than the limit is left as it is.
  const TriangleMesh same = SplitLongEdges(box, 1.0);
  EXPECT_EQ(same.vertices, box.vertices);
  EXPECT_EQ(same.faces, box.faces);
}

}  // namespace
}  // namespace posevote::geometry
