// Procedural closed meshes for synthetic objects: boxes, cylinders, L prisms, a box with a
// handle, and unions of grid cells.
//
// Frames and units: object frame, metres; faces wound counter-clockwise seen from outside
// (geometry/mesh.h). Every builder centres its output on the bounding-box centre (the BOP model
// origin, docs/references.md §7), so `geometry::ComputeModelInfo(mesh).center` is zero up to
// rounding. All functions are pure (no shared state) and safe to call from several threads at once.
#pragma once

#include <vector>

#include "posevote/geometry/mesh.h"

namespace posevote::synth {

using geometry::TriangleMesh;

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

}  // namespace posevote::synth
