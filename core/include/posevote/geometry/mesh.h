// Triangle meshes: model statistics as BOP defines them, editing, and seeded area-weighted surface
// sampling. The procedural shapes (boxes, cylinders, ...) are in synth/shapes.h.
//
// Frames and units: every mesh lives in its own object frame, in metres. Faces are wound
// counter-clockwise seen from outside, so (v1 − v0) × (v2 − v0) is the outward normal.
// All functions are pure (no shared state) and safe to call from several threads at once.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::geometry {

// Triangles as vertex-index triples, one per row.
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

// An indexed triangle mesh (object frame, metres).
struct TriangleMesh {
  Points3f vertices;  // V × 3
  Faces faces;        // F × 3, indices into vertices
};

// kInvalidArgument when a face index is outside [0, V) or a vertex is not finite. O(V + F).
util::Status ValidateMesh(const TriangleMesh& mesh);

// The mesh of a vertex list and a face list (indices into the vertices, not checked). O(V + F).
using VertexList = std::vector<Eigen::RowVector3f>;
using FaceList = std::vector<std::array<int, 3>>;
TriangleMesh MeshFromLists(const VertexList& vertices, const FaceList& faces);

// --- Statistics -----------------------------------------------------------------------------

// Model statistics in BOP's sense (models_info.json, docs/references.md §7):
//   diameter: the largest distance between two vertices (exact: brute force over all pairs,
//             O(V²): about 50 M pairs, ~0.1 s, for 10 k vertices);
//   bbox_min/bbox_max: the axis-aligned bounding box of the vertices;
//   center: the bounding-box centre (PVN3D/FFB6D use the mean of the box corners, docs/references.md §3.3);
//   radius: the largest distance from `center` to a vertex (pipeline::ObjectModel::radius; the
//           reference radius.txt is half the box diagonal, which is ≥ this value).
// All in metres. Empty input gives all zeros.
struct ModelInfo {
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero();
  Eigen::Vector3d bbox_max = Eigen::Vector3d::Zero();
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double diameter = 0;
  double radius = 0;
};
ModelInfo ComputeModelInfo(const Points3f& vertices);

// Centre of the axis-aligned bounding box of the points (zero for no points). O(V).
Eigen::Vector3d BoundingBoxCenter(const Points3f& vertices);

// Largest vertex-to-vertex distance (m); exact (the O(V²) loop's value), with pruning by the
// distance to the box centre: O(V log V) plus the pairs among the farthest points for an
// object's mesh, O(V²) for points all at one distance from that centre.
double Diameter(const Points3f& vertices);

// Signed volume by the divergence theorem, Σ_f (v0 · (v1 × v2)) / 6 (m³). Positive for a closed
// mesh with outward normals; negative when the winding is inverted. O(F).
double SignedVolume(const TriangleMesh& mesh);

// Total surface area (m²). O(F).
double SurfaceArea(const TriangleMesh& mesh);

// Unit outward normal of each face (F × 3); zero for a degenerate face. O(F).
Points3d FaceNormals(const TriangleMesh& mesh);

// Area-weighted vertex normals (V × 3): the unit sum of the (unnormalised) cross products of the
// faces using each vertex; zero for a vertex no face (of non-zero area) uses. O(V + F).
Points3f VertexNormals(const TriangleMesh& mesh);

// --- Editing --------------------------------------------------------------------------------

// The mesh with every vertex mapped by `target_from_mesh` (faces unchanged).
TriangleMesh TransformMesh(const TriangleMesh& mesh, const Rigid3d& target_from_mesh);

// Both meshes in one (b's indices shifted). Overlapping solids stay two closed shells.
TriangleMesh MergeMeshes(const TriangleMesh& a, const TriangleMesh& b);

// Merges vertices with bit-identical coordinates and drops faces that become degenerate.
// The procedural builders (synth/shapes.h) compute shared vertices by the same arithmetic, so exact equality is
// the right test. O((V + F) log V).
TriangleMesh WeldVertices(const TriangleMesh& mesh);

// The mesh refined until no edge is longer than `max_edge_m`: each pass splits, at its midpoint,
// the longest edge of every face whose longest edge is over the limit (longest-edge bisection,
// which keeps the triangles' shapes). An edge is split for both faces that share it, so a face
// with one split edge becomes 2 triangles, with two 3 (the quad cut along its shorter
// diagonal), with three 4 (the midpoint triangle), and a closed, oriented mesh stays closed and
// oriented. The original vertices are kept (first, in their order) and every new one is the
// midpoint of a surface edge, so all vertices lie on the original surface. A split edge ends in
// pieces between max_edge_m / 2 and max_edge_m, which spreads the vertices with a roughly
// uniform density over faces that were larger than the limit (within a factor of 2 across a
// box's faces: tests/geometry/mesh_test.cc); finer regions are left as they are.
// `max_edge_m` > 0 (PV_CHECK). O((V + F) log F) per pass, about 2·log2(longest edge /
// max_edge_m) passes.
TriangleMesh SplitLongEdges(const TriangleMesh& mesh, double max_edge_m);

// --- Sampling -------------------------------------------------------------------------------

// `num_points` points uniformly distributed over the surface (area-weighted choice of the face,
// then a uniform point in the triangle with the square-root barycentric map). Deterministic for
// a seed. Degenerate (zero-area) faces are never chosen. Errors: kInvalidArgument for
// num_points < 0 or an invalid mesh, kDegenerate when the surface area is zero.
// Complexity O(F + num_points·log F).
util::Result<Points3f> SampleSurface(const TriangleMesh& mesh, int num_points, std::uint64_t seed);

}  // namespace posevote::geometry
