#include "solvers/normals.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "posevote/geometry/kdtree.h"
#include "posevote/geometry/mesh.h"

namespace posevote::solvers {

namespace {
// Normalises every row in place; rows too short to normalise become zero.
void NormaliseRows(Points3f& normals) {
  for (Eigen::Index i = 0; i < normals.rows(); ++i) {
    const float norm = normals.row(i).norm();
    if (std::isfinite(norm) && norm > 1e-12f) {
      normals.row(i) /= norm;
    } else {
      normals.row(i).setZero();
    }
  }
}
}  // namespace

Points3f EstimateNormals(const Points3f& points, int neighbours) {
  std::vector<int> finite_rows;
  finite_rows.reserve(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    if (points.row(i).allFinite()) finite_rows.push_back(static_cast<int>(i));
  }
  Points3f finite(static_cast<Eigen::Index>(finite_rows.size()), 3);
  for (std::size_t j = 0; j < finite_rows.size(); ++j)
    finite.row(static_cast<Eigen::Index>(j)) = points.row(finite_rows[j]);
  const geometry::KdTree<float> index(std::move(finite));

  Points3f normals = Points3f::Zero(points.rows(), 3);
  std::vector<int> rows;
  std::vector<float> squared_distances;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen;
  for (std::size_t j = 0; j < finite_rows.size(); ++j) {
    const Eigen::Vector3f query = index.points().row(static_cast<Eigen::Index>(j)).transpose();
    rows.resize(static_cast<std::size_t>(std::max(0, neighbours)));
    squared_distances.resize(rows.size());
    const int found = index.KNearest(query.data(), neighbours, rows.data(), squared_distances.data());
    rows.resize(static_cast<std::size_t>(found));
    if (found < 3) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int r : rows) mean += index.points().row(r).transpose().cast<double>();
    mean /= found;
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (int r : rows) {
      const Eigen::Vector3d d = index.points().row(r).transpose().cast<double>() - mean;
      covariance.noalias() += d * d.transpose();
    }
    eigen.computeDirect(covariance / found);
    const Eigen::Vector3d& values = eigen.eigenvalues();  // ascending
    // A plane needs two clearly non-zero spreads; a line or a point has no normal.
    if (!(values(1) > 1e-10 * std::max(values(2), 1e-300))) continue;
    normals.row(finite_rows[j]) = eigen.eigenvectors().col(0).transpose().cast<float>();
  }
  NormaliseRows(normals);
  return normals;
}

util::Result<Points3f> ModelNormals(const pipeline::ObjectModel& model, int neighbours) {
  if (model.vertices.rows() == 0)
    return util::InvalidArgument("object model " + std::to_string(model.obj_id) + " has no vertices");
  if (!model.vertices.allFinite())
    return util::InvalidArgument("object model " + std::to_string(model.obj_id) + " has non-finite vertices");
  if (model.normals.rows() == model.vertices.rows()) {
    if (!model.normals.allFinite())
      return util::InvalidArgument("object model " + std::to_string(model.obj_id) + " has non-finite normals");
    Points3f normals = model.normals;
    NormaliseRows(normals);
    return normals;
  }
  if (model.faces.rows() > 0) {
    const geometry::TriangleMesh mesh{model.vertices, model.faces};
    if (util::Status valid = geometry::ValidateMesh(mesh); !valid.ok()) {
      return util::InvalidArgument("object model " + std::to_string(model.obj_id) + ": " + valid.message());
    }
    return geometry::VertexNormals(mesh);
  }
  return EstimateNormals(model.vertices, neighbours);
}

}  // namespace posevote::solvers
