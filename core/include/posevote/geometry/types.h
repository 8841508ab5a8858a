// Basic geometric types shared by every module. Units: metres and radians.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace posevote {

// N×3 point sets, one point per row. Float for per-point data (network outputs, samples);
// double for the handful of points that solvers work on.
using Points3f = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

namespace geometry {

// A rigid transform `target_from_source`: x_target = rotation * x_source + translation.
// Named after COLMAP's Rigid3d. Translation in metres.
struct Rigid3d {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Rigid3d operator*(const Rigid3d& other) const {
    return {rotation * other.rotation, rotation * other.translation + translation};
  }
  Rigid3d Inverse() const { return {rotation.transpose(), -(rotation.transpose() * translation)}; }
  Eigen::Matrix4d ToMatrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = rotation;
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
  // Applies the transform to every row.
  Points3d Apply(const Points3d& points) const {
    return (points * rotation.transpose()).rowwise() + translation.transpose();
  }
};

// Pinhole intrinsics as the reference code uses them: u = column, v = row, no half-pixel
// offset: u = fx·X/Z + cx, v = fy·Y/Z + cy. Pixels, image size in pixels.
struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
};

}  // namespace geometry
}  // namespace posevote
