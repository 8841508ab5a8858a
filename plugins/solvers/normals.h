// Surface normals for point-to-plane residuals (refiner/ceres) and point-to-plane ICP
// (refiner/icp). Normals are unit vectors in the frame of the points they belong to; their
// sign is not defined, which point-to-plane residuals do not need. A zero row means "no
// normal" (a vertex in no face, a point with too few neighbours); callers skip such rows.
// Pure functions: thread-safe.
#pragma once

#include <Eigen/Core>

#include "posevote/pipeline/types.h"
#include "posevote/util/status.h"

namespace posevote::solvers {

// Per point the normal of the least-squares plane through its `neighbours` nearest points
// (itself included): the eigenvector of the smallest eigenvalue of their covariance, as PCL's
// NormalEstimation computes it. The k-NN search uses geometry::KdTree (nanoflann): Debian's
// PCL searches through FLANN, which opens an OpenMP parallel region for every single-point
// query (~1.2 µs each on the 2-core build machine), about four times the search itself.
// O(N k log N). Non-finite points, and points whose neighbourhood is a line or a point (or
// has fewer than 3 points), get a zero normal.
Points3f EstimateNormals(const Points3f& points, int neighbours);

// The vertex normals a refiner uses for `model`: model.normals when it has one row per
// vertex, else the area-weighted normals of its faces (geometry::VertexNormals) when it has
// faces, else EstimateNormals over the vertices. The result has one row per vertex,
// normalised (rows that cannot be normalised are zero). kInvalidArgument for a model without vertices, non-finite vertices
// or normals, or bad faces.
util::Result<Points3f> ModelNormals(const pipeline::ObjectModel& model, int neighbours);

}  // namespace posevote::solvers
