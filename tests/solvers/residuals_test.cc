// The analytic Jacobians of refiner/ceres' cost functions against Ceres' numeric
// differentiation (ceres::GradientChecker, on the quaternion manifold), at random points.
#include "solvers/residuals.h"

#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "synthetic.h"

namespace posevote::solvers {
namespace {

// Central differences on smooth polynomials of O(1) values: agreement to ~1e-9 relative is
// expected; 1e-7 leaves room without letting a wrong term (an O(1) error) through.
constexpr double kRelativePrecision = 1e-7;

void ExpectJacobiansMatch(const ceres::CostFunction& cost, const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  const ceres::EigenQuaternionManifold quaternion_manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&quaternion_manifold, nullptr};
  const ceres::GradientChecker checker(&cost, &manifolds, ceres::NumericDiffOptions());
  const double* parameters[] = {q.coeffs().data(), t.data()};
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(parameters, kRelativePrecision, &results)) << results.error_log;
}

TEST(ResidualsTest, KeypointCostJacobian) {
  std::mt19937 rng(41);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Quaterniond q(testing::RandomRotation(rng));
    const Eigen::Vector3d t = testing::RandomPose(rng).translation;
    const Eigen::Matrix3d sqrt_information = Eigen::Matrix3d::Random() + 2 * Eigen::Matrix3d::Identity();
    const KeypointCost cost(0.05 * testing::RandomUnitVector(rng), t + 0.05 * testing::RandomUnitVector(rng),
                            sqrt_information);
    ExpectJacobiansMatch(cost, q, t);
  }
}

TEST(ResidualsTest, PointToPlaneCostJacobian) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Quaterniond q(testing::RandomRotation(rng));
    const Eigen::Vector3d t = testing::RandomPose(rng).translation;
    const PointToPlaneCost cost(t + 0.05 * testing::RandomUnitVector(rng), 0.05 * testing::RandomUnitVector(rng),
                                testing::RandomUnitVector(rng));
    ExpectJacobiansMatch(cost, q, t);
  }
}

TEST(ResidualsTest, RotatedVectorJacobianIsTheDerivativeOfEigensRotation) {
  std::mt19937 rng(43);
  const Eigen::Quaterniond q(testing::RandomRotation(rng));
  const Eigen::Vector3d y = testing::RandomUnitVector(rng);
  const Eigen::Matrix<double, 3, 4> analytic = RotatedVectorJacobian(q, y);
  for (int k = 0; k < 4; ++k) {
    const double h = 1e-6;
    Eigen::Quaterniond plus = q, minus = q;
    plus.coeffs()(k) += h;
    minus.coeffs()(k) -= h;
    // Eigen's q * y is the polynomial in the file comment for any q, unit or not.
    const Eigen::Vector3d numeric = (plus * y - minus * y) / (2 * h);
    EXPECT_LT((numeric - analytic.col(k)).norm(), 1e-8) << "coefficient " << k;
  }
}

}  // namespace
}  // namespace posevote::solvers
