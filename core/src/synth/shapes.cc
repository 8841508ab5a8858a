#include "posevote/synth/shapes.h"

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>

#include "posevote/util/check.h"

namespace posevote::synth {
namespace {

// Lattice coordinates along one axis: the breaks, with each interval split into equal parts no
// longer than max_edge_m. start[i] is the lattice index of break i.
struct AxisLattice {
  std::vector<double> values;
  std::vector<int> start;
};

AxisLattice RefineBreaks(const std::vector<double>& breaks, double max_edge_m) {
  AxisLattice lattice;
  for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
    const double length = breaks[i + 1] - breaks[i];
    const int parts = max_edge_m > 0 ? std::max(1, static_cast<int>(std::ceil(length / max_edge_m - 1e-9))) : 1;
    lattice.start.push_back(static_cast<int>(lattice.values.size()));
    for (int m = 0; m < parts; ++m) lattice.values.push_back(breaks[i] + length * m / parts);
  }
  lattice.start.push_back(static_cast<int>(lattice.values.size()));
  lattice.values.push_back(breaks.back());
  return lattice;
}

// Collects triangles with duplicated vertices; WeldVertices makes the mesh indexed.
class SoupBuilder {
 public:
  int AddVertex(const Eigen::Vector3d& p) {
    vertices_.push_back(p.cast<float>());
    return static_cast<int>(vertices_.size()) - 1;
  }
  void AddTriangle(int a, int b, int c) { faces_.push_back({a, b, c}); }
  TriangleMesh Build() const { return geometry::MeshFromLists(vertices_, faces_); }

 private:
  geometry::VertexList vertices_;
  geometry::FaceList faces_;
};

// Emits the lattice-subdivided rectangle of the cell face with outward normal ±e_axis at
// coordinate `level` on that axis. (b, c) are the next two axes in cyclic order, so
// e_b × e_c = e_axis; [b0, b1] and [c0, c1] are lattice index ranges.
void AddLatticeFace(const std::array<const AxisLattice*, 3>& lattice, const Eigen::Vector3d& offset, int axis,
                    double level, bool positive, std::array<int, 2> b_range, std::array<int, 2> c_range,
                    SoupBuilder& soup) {
  const int b = (axis + 1) % 3;
  const int c = (axis + 2) % 3;
  auto corner = [&](int ib, int ic) {
    Eigen::Vector3d p;
    p[axis] = level;
    p[b] = lattice[b]->values[ib];
    p[c] = lattice[c]->values[ic];
    return soup.AddVertex(p - offset);
  };
  for (int ib = b_range[0]; ib < b_range[1]; ++ib) {
    for (int ic = c_range[0]; ic < c_range[1]; ++ic) {
      const int p00 = corner(ib, ic), p10 = corner(ib + 1, ic), p11 = corner(ib + 1, ic + 1), p01 = corner(ib, ic + 1);
      if (positive) {
        soup.AddTriangle(p00, p10, p11);
        soup.AddTriangle(p00, p11, p01);
      } else {
        soup.AddTriangle(p00, p11, p10);
        soup.AddTriangle(p00, p01, p11);
      }
    }
  }
}

}  // namespace

bool CellGrid::Filled(int i, int j, int k) const {
  const int nx = static_cast<int>(x_breaks.size()) - 1;
  const int ny = static_cast<int>(y_breaks.size()) - 1;
  const int nz = static_cast<int>(z_breaks.size()) - 1;
  if (i < 0 || j < 0 || k < 0 || i >= nx || j >= ny || k >= nz) return false;
  const int index = (k * ny + j) * nx + i;
  return filled[static_cast<std::size_t>(index)];
}

TriangleMesh MakeOrthogonalPolyhedron(const CellGrid& grid, double max_edge_m) {
  const std::array<const std::vector<double>*, 3> breaks = {&grid.x_breaks, &grid.y_breaks, &grid.z_breaks};
  std::array<int, 3> cells{};
  for (int a = 0; a < 3; ++a) {
    PV_CHECK_MSG(breaks[a]->size() >= 2, "a cell grid needs at least two breaks per axis");
    PV_CHECK_MSG(std::adjacent_find(breaks[a]->begin(), breaks[a]->end(), std::greater_equal<>()) == breaks[a]->end(),
                 "cell grid breaks must be strictly increasing");
    cells[a] = static_cast<int>(breaks[a]->size()) - 1;
  }
  PV_CHECK(grid.filled.size() == static_cast<std::size_t>(cells[0] * cells[1] * cells[2]));
  const std::array<AxisLattice, 3> lattices = {RefineBreaks(grid.x_breaks, max_edge_m),
                                               RefineBreaks(grid.y_breaks, max_edge_m),
                                               RefineBreaks(grid.z_breaks, max_edge_m)};
  const std::array<const AxisLattice*, 3> lattice = {&lattices[0], &lattices[1], &lattices[2]};

  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  auto for_each_filled_cell = [&](auto&& visit) {
    for (int k = 0; k < cells[2]; ++k) {
      for (int j = 0; j < cells[1]; ++j) {
        for (int i = 0; i < cells[0]; ++i) {
          if (grid.Filled(i, j, k)) visit(std::array<int, 3>{i, j, k});
        }
      }
    }
  };
  for_each_filled_cell([&](const std::array<int, 3>& cell) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], (*breaks[a])[cell[a]]);
      hi[a] = std::max(hi[a], (*breaks[a])[cell[a] + 1]);
    }
  });
  PV_CHECK_MSG(lo.allFinite(), "a cell grid needs at least one filled cell");
  const Eigen::Vector3d offset = 0.5 * (lo + hi);

  SoupBuilder soup;
  for_each_filled_cell([&](const std::array<int, 3>& cell) {
    for (int axis = 0; axis < 3; ++axis) {
      const int b = (axis + 1) % 3;
      const int c = (axis + 2) % 3;
      const std::array<int, 2> b_range = {lattice[b]->start[cell[b]], lattice[b]->start[cell[b] + 1]};
      const std::array<int, 2> c_range = {lattice[c]->start[cell[c]], lattice[c]->start[cell[c] + 1]};
      for (const int side : {-1, 1}) {
        std::array<int, 3> neighbour = cell;
        neighbour[axis] += side;
        if (grid.Filled(neighbour[0], neighbour[1], neighbour[2])) continue;
        const double level = (*breaks[axis])[cell[axis] + (side > 0 ? 1 : 0)];
        AddLatticeFace(lattice, offset, axis, level, side > 0, b_range, c_range, soup);
      }
    }
  });
  return geometry::WeldVertices(soup.Build());
}

TriangleMesh MakeBox(double size_x, double size_y, double size_z, double max_edge_m) {
  PV_CHECK_MSG(size_x > 0 && size_y > 0 && size_z > 0, "box sizes must be positive");
  CellGrid grid;
  grid.x_breaks = {-size_x / 2, size_x / 2};
  grid.y_breaks = {-size_y / 2, size_y / 2};
  grid.z_breaks = {-size_z / 2, size_z / 2};
  grid.filled = {true};
  return MakeOrthogonalPolyhedron(grid, max_edge_m);
}

TriangleMesh MakeLBlock(double long_arm_m, double short_arm_m, double thickness_m, double depth_m, double max_edge_m) {
  PV_CHECK_MSG(thickness_m > 0 && depth_m > 0 && long_arm_m > thickness_m && short_arm_m > thickness_m,
               "L block: the arms must be longer than the thickness, all sizes positive");
  CellGrid grid;
  grid.x_breaks = {0, thickness_m, long_arm_m};
  grid.y_breaks = {0, thickness_m, short_arm_m};
  grid.z_breaks = {0, depth_m};
  // Cells (i, j): (0,0) the corner, (1,0) the long arm, (0,1) the short arm.
  grid.filled = {true, true, true, false};
  return MakeOrthogonalPolyhedron(grid, max_edge_m);
}

TriangleMesh MakeBoxWithHandle(double size_x, double size_y, double size_z, double handle_x, double handle_y,
                               double handle_z, double max_edge_m) {
  PV_CHECK_MSG(size_x > 0 && size_y > 0 && size_z > 0 && handle_x > 0, "box with handle: sizes must be positive");
  PV_CHECK_MSG(handle_y > 0 && handle_y < size_y && handle_z > 0 && handle_z < size_z,
               "box with handle: the handle must be smaller than the box face");
  // The handle spans y ∈ [y0, y0 + handle_y], z ∈ [z0, z0 + handle_z] on the +x face, placed a
  // quarter of the remaining margin from the −y and −z edges, so it is off-centre on both axes.
  const double y0 = (size_y - handle_y) / 4;
  const double z0 = (size_z - handle_z) / 4;
  CellGrid grid;
  grid.x_breaks = {0, size_x, size_x + handle_x};
  grid.y_breaks = {0, y0, y0 + handle_y, size_y};
  grid.z_breaks = {0, z0, z0 + handle_z, size_z};
  constexpr std::size_t kNx = 2, kNy = 3, kNz = 3;
  grid.filled.assign(kNx * kNy * kNz, false);
  for (std::size_t k = 0; k < kNz; ++k) {
    for (std::size_t j = 0; j < kNy; ++j) grid.filled[(k * kNy + j) * kNx] = true;
  }
  grid.filled[(1 * kNy + 1) * kNx + 1] = true;
  return MakeOrthogonalPolyhedron(grid, max_edge_m);
}

TriangleMesh MakeCylinder(double radius, double height, int segments, double max_edge_m) {
  PV_CHECK_MSG(radius > 0 && height > 0 && segments >= 3, "cylinder: radius, height > 0 and segments >= 3");
  const int side_rings = max_edge_m > 0 ? std::max(1, static_cast<int>(std::ceil(height / max_edge_m - 1e-9))) : 1;
  const int cap_rings = max_edge_m > 0 ? std::max(1, static_cast<int>(std::ceil(radius / max_edge_m - 1e-9))) : 1;
  geometry::VertexList vertices;
  geometry::FaceList faces;
  auto add_vertex = [&](double r, int k, double z) {
    const double angle = 2 * std::numbers::pi * k / segments;
    vertices.emplace_back(static_cast<float>(r * std::cos(angle)), static_cast<float>(r * std::sin(angle)),
                          static_cast<float>(z));
    return static_cast<int>(vertices.size()) - 1;
  };
  // Side rings l = 0 (bottom) .. side_rings (top); index ring(l, k).
  Eigen::MatrixXi side(side_rings + 1, segments);
  for (int l = 0; l <= side_rings; ++l) {
    const double z = l == side_rings ? height / 2 : -height / 2 + height * l / side_rings;
    for (int k = 0; k < segments; ++k) side(l, k) = add_vertex(radius, k, z);
  }
  auto ring = [&](int l, int k) { return side(l, k % segments); };
  for (int l = 0; l < side_rings; ++l) {
    for (int k = 0; k < segments; ++k) {
      // Outward: counter-clockwise seen from outside the side wall (angle increases to the right
      // when z points up, so (k, l) → (k+1, l) → (k+1, l+1)).
      faces.push_back({ring(l, k), ring(l, k + 1), ring(l + 1, k + 1)});
      faces.push_back({ring(l, k), ring(l + 1, k + 1), ring(l + 1, k)});
    }
  }
  // Caps: concentric rings m = 1 .. cap_rings, the outer one being the side's end ring.
  for (const bool top : {false, true}) {
    const double z = top ? height / 2 : -height / 2;
    const int centre = add_vertex(0, 0, z);
    std::vector<int> previous;
    for (int m = 1; m <= cap_rings; ++m) {
      std::vector<int> current(static_cast<std::size_t>(segments));
      for (int k = 0; k < segments; ++k) {
        current[static_cast<std::size_t>(k)] =
            m == cap_rings ? ring(top ? side_rings : 0, k) : add_vertex(radius * m / cap_rings, k, z);
      }
      for (int k = 0; k < segments; ++k) {
        const int a = current[static_cast<std::size_t>(k)];
        const int b = current[static_cast<std::size_t>((k + 1) % segments)];
        if (m == 1) {
          // Top cap: counter-clockwise seen from +z; bottom: from −z.
          faces.push_back(top ? std::array<int, 3>{centre, a, b} : std::array<int, 3>{centre, b, a});
        } else {
          const int c = previous[static_cast<std::size_t>(k)];
          const int d = previous[static_cast<std::size_t>((k + 1) % segments)];
          if (top) {
            faces.push_back({c, a, b});
            faces.push_back({c, b, d});
          } else {
            faces.push_back({c, b, a});
            faces.push_back({c, d, b});
          }
        }
      }
      previous = std::move(current);
    }
  }
  return geometry::MeshFromLists(vertices, faces);
}

}  // namespace posevote::synth
