// Cost functions of refiner/ceres with analytic Jacobians (ceres::SizedCostFunction), so that
// a 2000-residual point-to-plane solve is not dominated by automatic differentiation.
//
// Parameters, as Ceres sees them: q = rotation quaternion in Eigen's coefficient order
// (x, y, z, w), meant for ceres::EigenQuaternionManifold; t = translation (m). The rotation
// of a vector is Eigen's formula  R(q) y = y + 2w (u × y) + 2 u × (u × y)  with u = (x, y, z),
// whose derivative with respect to (u, w) is (RotatedVectorJacobian)
//   ∂/∂u = 2 (u·y) I + 2 u yᵀ − 4 y uᵀ − 2w [y]×,   ∂/∂w = 2 u × y
// (exact for any q; equal to R(q) y's derivative on the unit sphere, which is all the manifold
// uses). Residuals are in metres. Frames: model points, vertices and normals in the object
// frame; keypoints and observed points in the camera frame.
// Thread-safety: the cost functions are immutable after construction.
#pragma once

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace posevote::solvers {

// ∂(R(q) y) / ∂(q.x, q.y, q.z, q.w), the 3 × 4 matrix above.
inline Eigen::Matrix<double, 3, 4> RotatedVectorJacobian(const Eigen::Quaterniond& q, const Eigen::Vector3d& y) {
  const Eigen::Vector3d u = q.vec();
  Eigen::Matrix3d skew_y;
  skew_y << 0, -y.z(), y.y(), y.z(), 0, -y.x(), -y.y(), y.x(), 0;
  Eigen::Matrix<double, 3, 4> jacobian;
  jacobian.leftCols<3>() =
      2 * u.dot(y) * Eigen::Matrix3d::Identity() + 2 * u * y.transpose() - 4 * y * u.transpose() - 2 * q.w() * skew_y;
  jacobian.col(3) = 2 * u.cross(y);
  return jacobian;
}

// r = S (R a + t − b): a keypoint residual whitened by the 3 × 3 matrix S.
class KeypointCost final : public ceres::SizedCostFunction<3, 4, 3> {
 public:
  KeypointCost(const Eigen::Vector3d& model, const Eigen::Vector3d& observed, const Eigen::Matrix3d& sqrt_information)
      : model_(model), observed_(observed), sqrt_information_(sqrt_information) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Quaterniond> rotation(parameters[0]);
    const Eigen::Map<const Eigen::Vector3d> translation(parameters[1]);
    Eigen::Map<Eigen::Vector3d> residual(residuals);
    residual = sqrt_information_ * (rotation * model_ + translation - observed_);
    if (jacobians == nullptr) return true;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 4, Eigen::RowMajor>> d_rotation(jacobians[0]);
      d_rotation = sqrt_information_ * RotatedVectorJacobian(rotation, model_);
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> d_translation(jacobians[1]);
      d_translation = sqrt_information_;
    }
    return true;
  }

 private:
  Eigen::Vector3d model_;
  Eigen::Vector3d observed_;
  Eigen::Matrix3d sqrt_information_;
};

// r = (R n) · (p − (R v + t)): signed distance of the observed point p from the tangent plane
// at the posed model vertex v with normal n.
class PointToPlaneCost final : public ceres::SizedCostFunction<1, 4, 3> {
 public:
  PointToPlaneCost(const Eigen::Vector3d& observed, const Eigen::Vector3d& vertex, const Eigen::Vector3d& normal)
      : observed_(observed), vertex_(vertex), normal_(normal) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Quaterniond> rotation(parameters[0]);
    const Eigen::Map<const Eigen::Vector3d> translation(parameters[1]);
    const Eigen::Vector3d normal = rotation * normal_;
    const Eigen::Vector3d offset = observed_ - rotation * vertex_ - translation;
    residuals[0] = normal.dot(offset);
    if (jacobians == nullptr) return true;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 1, 4>> d_rotation(jacobians[0]);
      d_rotation = offset.transpose() * RotatedVectorJacobian(rotation, normal_) -
                   normal.transpose() * RotatedVectorJacobian(rotation, vertex_);
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 1, 3>> d_translation(jacobians[1]);
      d_translation = -normal.transpose();
    }
    return true;
  }

 private:
  Eigen::Vector3d observed_;
  Eigen::Vector3d vertex_;
  Eigen::Vector3d normal_;
};

}  // namespace posevote::solvers
