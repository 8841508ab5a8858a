// Triangle meshes: procedural closed meshes, model statistics as BOP defines them, and seeded
// area-weighted surface sampling.
//
// Frames and units: every mesh lives in its own object frame, in metres. Faces are wound
// counter-clockwise seen from outside, so (v1 − v0) × (v2 − v0) is the outward normal.
// The procedural builders centre their output on the bounding-box centre (the BOP model origin,
// docs/references.md §7), so `ComputeModelInfo(mesh).center` is zero up to rounding.
// All functions are pure (no shared state) and safe to call from several threads at once.
#pragma once

#include <Eigen/Core>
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

// --- Procedural meshes ----------------------------------------------------------------------
// All are closed 2-manifolds with shared (welded) vertices and outward normals. `max_edge_m`
// subdivides flat faces into a lattice whose cells are at most that long on each side (0: no
// subdivision), which makes the vertices a dense, roughly uniform model point set in the way
// BOP's models_eval are. Sizes must be positive (PV_CHECK: these are programmer-supplied).

// Axis-aligned box of size_x × size_y × size_z. Without subdivision: 8 vertices, 12 triangles.
TriangleMesh MakeBox(double size_x, double size_y, double size_z, double max_edge_m = 0);

// Cylinder around the z axis, z ∈ [−height/2, height/2]. The circles are regular polygons with
// `segments` ≥ 3 corners (vertex k at angle 2πk/segments, k = 0 on +x), so the mesh is the
// inscribed prism: volume = ½·segments·r²·sin(2π/segments)·h. Subdivision adds rings on the side
// and concentric rings on the caps (the cap centre is a vertex).
TriangleMesh MakeCylinder(double radius, double height, int segments, double max_edge_m = 0);

// A union of axis-aligned cells on a rectilinear grid ("orthogonal polyhedron"), recentred on its
// bounding-box centre. `x_breaks`, `y_breaks` and `z_breaks` are strictly increasing grid
// coordinates (at least two each); `filled(i, j, k)` says whether cell
// [x_i, x_{i+1}] × [y_j, y_{j+1}] × [z_k, z_{k+1}] is solid. Only faces between a solid and an
// empty cell are emitted, so there are no interior faces. The filled cells must form a
// 2-manifold solid (no two cells touching only along an edge or a corner).
// Complexity O(cells + output).
struct CellGrid {
  std::vector<double> x_breaks, y_breaks, z_breaks;
  std::vector<bool> filled;  // (i, j, k) at index (k·ny + j)·nx + i, nx = x_breaks.size() − 1, ...
  bool Filled(int i, int j, int k) const;
};
TriangleMesh MakeOrthogonalPolyhedron(const CellGrid& grid, double max_edge_m = 0);

// An "L" prism: an arm of length `long_arm_m` along x and one of length `short_arm_m` along y,
// both `thickness_m` wide, extruded `depth_m` along z. With unequal arms it has no rotational
// symmetry, so poses are unambiguous.
TriangleMesh MakeLBlock(double long_arm_m, double short_arm_m, double thickness_m, double depth_m,
                        double max_edge_m = 0);

// A box with a smaller block ("handle") on its +x face, off-centre in y and z so that no
// rotation other than the identity maps the solid onto itself.
TriangleMesh MakeBoxWithHandle(double size_x, double size_y, double size_z, double handle_x, double handle_y,
                               double handle_z, double max_edge_m = 0);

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
// The procedural builders compute shared vertices by the same arithmetic, so exact equality is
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
