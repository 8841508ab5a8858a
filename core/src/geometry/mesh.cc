#include "posevote/geometry/mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>
#include <string>

#include "posevote/util/check.h"

namespace posevote::geometry {

util::Status ValidateMesh(const TriangleMesh& mesh) {
  const Eigen::Index num_vertices = mesh.vertices.rows();
  if (!mesh.vertices.allFinite()) return util::InvalidArgument("mesh has a non-finite vertex coordinate");
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int index = mesh.faces(f, k);
      if (index < 0 || index >= num_vertices) {
        return util::InvalidArgument("face " + std::to_string(f) + " refers to vertex " + std::to_string(index) +
                                     " of a mesh with " + std::to_string(num_vertices) + " vertices");
      }
    }
  }
  return util::Status::Ok();
}

TriangleMesh MeshFromLists(const VertexList& vertices, const FaceList& faces) {
  TriangleMesh mesh;
  mesh.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (std::size_t i = 0; i < vertices.size(); ++i) mesh.vertices.row(static_cast<Eigen::Index>(i)) = vertices[i];
  mesh.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t i = 0; i < faces.size(); ++i) {
    mesh.faces.row(static_cast<Eigen::Index>(i)) << faces[i][0], faces[i][1], faces[i][2];
  }
  return mesh;
}

double Diameter(const Points3f& vertices) {
  const Eigen::Index n = vertices.rows();
  if (n < 2) return 0;
  const Points3d points = vertices.cast<double>();
  // Exact, with pruning: for any c (the box centre), |p_i − p_j| ≤ r_i + r_j with r = |p − c|.
  // With the points in decreasing r, no pair (a, b < a) with r_a + r_b ≤ the best distance so far
  // can beat it, and neither can any later pair of a or any later a. The bound gets a 1e-9
  // relative margin so that rounding never prunes a pair the full O(V²) loop would pick: the
  // result is that loop's. Most points of an object lie well inside the sphere of the farthest
  // ones, so a mesh of 10⁵ vertices takes milliseconds; points all at one distance from c
  // (a sphere) stay O(V²).
  const Eigen::RowVector3d c = 0.5 * (points.colwise().minCoeff() + points.colwise().maxCoeff());
  std::vector<std::pair<double, Eigen::Index>> order(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = {(points.row(i) - c).norm(), i};
  std::sort(order.begin(), order.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  constexpr double kMargin = 1 + 1e-9;
  // A first lower bound: the point farthest from the farthest one from c.
  double best_sq = 0;
  const Eigen::RowVector3d first = points.row(order[0].second);
  for (Eigen::Index i = 0; i < n; ++i) best_sq = std::max(best_sq, (points.row(i) - first).squaredNorm());
  double best = std::sqrt(best_sq);
  for (std::size_t a = 1; a < order.size(); ++a) {
    const double r_a = order[a].first;
    if ((r_a + order[0].first) * kMargin <= best) break;
    const Eigen::RowVector3d p_a = points.row(order[a].second);
    for (std::size_t b = 0; b < a; ++b) {
      if ((r_a + order[b].first) * kMargin <= best) break;
      const double d_sq = (p_a - points.row(order[b].second)).squaredNorm();
      if (d_sq > best_sq) {
        best_sq = d_sq;
        best = std::sqrt(best_sq);
      }
    }
  }
  return best;
}

Eigen::Vector3d BoundingBoxCenter(const Points3f& vertices) {
  if (vertices.rows() == 0) return Eigen::Vector3d::Zero();
  return 0.5 *
         (vertices.colwise().minCoeff().cast<double>() + vertices.colwise().maxCoeff().cast<double>()).transpose();
}

ModelInfo ComputeModelInfo(const Points3f& vertices) {
  ModelInfo info;
  if (vertices.rows() == 0) return info;
  const Points3d points = vertices.cast<double>();
  info.bbox_min = points.colwise().minCoeff().transpose();
  info.bbox_max = points.colwise().maxCoeff().transpose();
  info.center = 0.5 * (info.bbox_min + info.bbox_max);
  info.radius = std::sqrt((points.rowwise() - info.center.transpose()).rowwise().squaredNorm().maxCoeff());
  info.diameter = Diameter(vertices);
  return info;
}

double SignedVolume(const TriangleMesh& mesh) {
  double six_volume = 0;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>().transpose();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>().transpose();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>().transpose();
    six_volume += a.dot(b.cross(c));
  }
  return six_volume / 6;
}

namespace {
Eigen::Vector3d FaceCross(const TriangleMesh& mesh, Eigen::Index f) {
  const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>().transpose();
  const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>().transpose();
  const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>().transpose();
  return (b - a).cross(c - a);
}
}  // namespace

double SurfaceArea(const TriangleMesh& mesh) {
  double twice_area = 0;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) twice_area += FaceCross(mesh, f).norm();
  return twice_area / 2;
}

Points3d FaceNormals(const TriangleMesh& mesh) {
  Points3d normals(mesh.faces.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d n = FaceCross(mesh, f);
    const double length = n.norm();
    normals.row(f) = length > 0 ? Eigen::RowVector3d(n.transpose() / length) : Eigen::RowVector3d::Zero();
  }
  return normals;
}

Points3f VertexNormals(const TriangleMesh& mesh) {
  Points3d sum = Points3d::Zero(mesh.vertices.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d n = FaceCross(mesh, f);
    for (int i = 0; i < 3; ++i) sum.row(mesh.faces(f, i)) += n.transpose();
  }
  for (Eigen::Index v = 0; v < sum.rows(); ++v) {
    const double norm = sum.row(v).norm();
    if (norm > 0) sum.row(v) /= norm;
  }
  return sum.cast<float>();
}

TriangleMesh TransformMesh(const TriangleMesh& mesh, const Rigid3d& target_from_mesh) {
  TriangleMesh out;
  out.vertices = target_from_mesh.Apply(mesh.vertices.cast<double>()).cast<float>();
  out.faces = mesh.faces;
  return out;
}

TriangleMesh MergeMeshes(const TriangleMesh& a, const TriangleMesh& b) {
  TriangleMesh out;
  out.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  out.vertices << a.vertices, b.vertices;
  out.faces.resize(a.faces.rows() + b.faces.rows(), 3);
  out.faces.topRows(a.faces.rows()) = a.faces;
  out.faces.bottomRows(b.faces.rows()) = b.faces.array() + static_cast<int>(a.vertices.rows());
  return out;
}

TriangleMesh WeldVertices(const TriangleMesh& mesh) {
  std::map<std::array<float, 3>, int> index_of;
  std::vector<int> remap(static_cast<std::size_t>(mesh.vertices.rows()));
  VertexList kept;
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    const std::array<float, 3> key = {mesh.vertices(v, 0), mesh.vertices(v, 1), mesh.vertices(v, 2)};
    const auto [it, inserted] = index_of.emplace(key, static_cast<int>(kept.size()));
    if (inserted) kept.push_back(mesh.vertices.row(v));
    remap[static_cast<std::size_t>(v)] = it->second;
  }
  FaceList faces;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const std::array<int, 3> face = {remap[static_cast<std::size_t>(mesh.faces(f, 0))],
                                     remap[static_cast<std::size_t>(mesh.faces(f, 1))],
                                     remap[static_cast<std::size_t>(mesh.faces(f, 2))]};
    if (face[0] != face[1] && face[1] != face[2] && face[0] != face[2]) faces.push_back(face);
  }
  return MeshFromLists(kept, faces);
}

TriangleMesh SplitLongEdges(const TriangleMesh& mesh, double max_edge_m) {
  PV_CHECK(max_edge_m > 0);
  std::vector<Eigen::Vector3d> positions(static_cast<std::size_t>(mesh.vertices.rows()));
  for (Eigen::Index v = 0; v < mesh.vertices.rows(); ++v) {
    positions[static_cast<std::size_t>(v)] = mesh.vertices.row(v).cast<double>().transpose();
  }
  FaceList faces(static_cast<std::size_t>(mesh.faces.rows()));
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    faces[static_cast<std::size_t>(f)] = {mesh.faces(f, 0), mesh.faces(f, 1), mesh.faces(f, 2)};
  }
  const double max_sq = max_edge_m * max_edge_m;
  const auto length_sq = [&](int a, int b) {
    return (positions[static_cast<std::size_t>(a)] - positions[static_cast<std::size_t>(b)]).squaredNorm();
  };
  const auto key = [](int a, int b) { return std::pair<int, int>(std::min(a, b), std::max(a, b)); };
  // Each pass splits the longest edge of every face that has one over the limit (and, so that
  // the mesh stays conforming, that edge in the face across it too).
  for (int pass = 0; pass < 256; ++pass) {
    std::map<std::pair<int, int>, int> midpoints;  // edge (low, high index) → its midpoint's index
    for (const std::array<int, 3>& f : faces) {
      int longest = 0;
      for (int k = 1; k < 3; ++k) {
        if (length_sq(f[k], f[(k + 1) % 3]) > length_sq(f[longest], f[(longest + 1) % 3])) longest = k;
      }
      if (length_sq(f[longest], f[(longest + 1) % 3]) > max_sq) midpoints.emplace(key(f[longest], f[(longest + 1) % 3]), -1);
    }
    const auto midpoint = [&](int a, int b) {
      const auto it = midpoints.find(key(a, b));
      if (it == midpoints.end()) return -1;
      const bool inserted = it->second < 0;
      if (inserted) {
        it->second = static_cast<int>(positions.size());
        positions.push_back(0.5 * (positions[static_cast<std::size_t>(a)] + positions[static_cast<std::size_t>(b)]));
      }
      return it->second;
    };
    FaceList next;
    next.reserve(faces.size());
    for (const std::array<int, 3>& f : faces) {
      // m[i]: the midpoint of the edge opposite corner i (−1: not split).
      const std::array<int, 3> m = {midpoint(f[1], f[2]), midpoint(f[2], f[0]), midpoint(f[0], f[1])};
      const int splits = (m[0] >= 0) + (m[1] >= 0) + (m[2] >= 0);
      if (splits == 0) {
        next.push_back(f);
      } else if (splits == 3) {
        next.push_back({f[0], m[2], m[1]});
        next.push_back({m[2], f[1], m[0]});
        next.push_back({m[1], m[0], f[2]});
        next.push_back({m[0], m[1], m[2]});
      } else {
        // Rotate so that corner a = f[i] is opposite the one split edge (splits 1), or the one
        // edge left whole is opposite a (splits 2, then the split edges meet at a).
        int i = 0;
        while ((splits == 1) != (m[i] >= 0)) ++i;
        const int a = f[i], b = f[(i + 1) % 3], c = f[(i + 2) % 3];
        if (splits == 1) {
          next.push_back({a, b, m[i]});
          next.push_back({a, m[i], c});
        } else {
          const int m_ab = m[(i + 2) % 3], m_ca = m[(i + 1) % 3];
          next.push_back({a, m_ab, m_ca});
          if (length_sq(m_ab, c) <= length_sq(b, m_ca)) {  // the quad m_ab, b, c, m_ca
            next.push_back({m_ab, b, c});
            next.push_back({m_ab, c, m_ca});
          } else {
            next.push_back({m_ab, b, m_ca});
            next.push_back({b, c, m_ca});
          }
        }
      }
    }
    faces = std::move(next);
    if (midpoints.empty()) break;
  }
  VertexList vertices(positions.size());
  for (std::size_t v = 0; v < positions.size(); ++v) vertices[v] = positions[v].cast<float>().transpose();
  return MeshFromLists(vertices, faces);
}

util::Result<Points3f> SampleSurface(const TriangleMesh& mesh, int num_points, std::uint64_t seed) {
  if (num_points < 0) return util::InvalidArgument("num_points must be non-negative");
  PV_RETURN_IF_ERROR(ValidateMesh(mesh));
  std::vector<double> cumulative_area(static_cast<std::size_t>(mesh.faces.rows()));
  double total = 0;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    total += FaceCross(mesh, f).norm() / 2;
    cumulative_area[static_cast<std::size_t>(f)] = total;
  }
  if (!(total > 0)) return util::Degenerate("the mesh has zero surface area");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  Points3f samples(num_points, 3);
  for (int i = 0; i < num_points; ++i) {
    // upper_bound skips faces of zero area: their cumulative value equals the previous one.
    const double target = uniform(rng) * total;
    const auto it = std::upper_bound(cumulative_area.begin(), cumulative_area.end(), target);
    const Eigen::Index f =
        std::min<Eigen::Index>(it - cumulative_area.begin(), static_cast<Eigen::Index>(cumulative_area.size()) - 1);
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0)).cast<double>().transpose();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1)).cast<double>().transpose();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2)).cast<double>().transpose();
    // Uniform in the triangle: p = (1 − √r1)·a + √r1·(1 − r2)·b + √r1·r2·c (Osada et al. 2002).
    const double s = std::sqrt(uniform(rng));
    const double r2 = uniform(rng);
    samples.row(i) = ((1 - s) * a + s * (1 - r2) * b + s * r2 * c).cast<float>().transpose();
  }
  return samples;
}

}  // namespace posevote::geometry
