// The analytic Jacobians of refiner/ceres' cost functions against central differences on the
// quaternion manifold, at random points.
//
// ceres::GradientChecker would do the same, but its ProbeResults hold Eigen matrices that the
// prebuilt Ceres allocates and this TU frees: under -DPOSEVOTE_SANITIZE=ON Eigen switches to its
// own aligned allocator (it does not trust ASan's malloc alignment), and the two sides then
// disagree about the allocation header. Every buffer here is this TU's own.
#include "solvers/residuals.h"

#include <ceres/manifold.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "synthetic.h"

namespace posevote::solvers {
namespace {

// Tangent-space Jacobian of `cost` at (q, t): the analytic ambient Jacobians times the
// manifold's plus-Jacobian, against central differences of the residuals through
// Manifold::Plus. Step 1e-6 on O(1) smooth functions: truncation ~1e-12, rounding ~1e-10, so
// 1e-7 relative leaves room without letting a wrong term (an O(1) error) through.
void ExpectJacobiansMatch(const ceres::CostFunction& cost, const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  constexpr double kStep = 1e-6;
  constexpr double kTolerance = 1e-7;
  const int num_residuals = cost.num_residuals();
  const ceres::EigenQuaternionManifold manifold;
  double rotation[4] = {q.x(), q.y(), q.z(), q.w()};
  double translation[3] = {t.x(), t.y(), t.z()};
  auto evaluate = [&](const double* r, const double* x, double* residuals, double* d_rotation, double* d_translation) {
    const double* parameters[] = {r, x};
    double* jacobians[] = {d_rotation, d_translation};
    ASSERT_TRUE(cost.Evaluate(parameters, residuals, d_rotation == nullptr ? nullptr : jacobians));
  };
  std::vector<double> residuals(static_cast<std::size_t>(num_residuals));
  std::vector<double> d_rotation(static_cast<std::size_t>(num_residuals) * 4);
  std::vector<double> d_translation(static_cast<std::size_t>(num_residuals) * 3);
  evaluate(rotation, translation, residuals.data(), d_rotation.data(), d_translation.data());
  double plus_jacobian[4 * 3];
  ASSERT_TRUE(manifold.PlusJacobian(rotation, plus_jacobian));

  std::vector<double> plus(residuals.size()), minus(residuals.size());
  for (int k = 0; k < 6; ++k) {
    double rotation_plus[4], rotation_minus[4], translation_plus[3], translation_minus[3];
    std::copy(rotation, rotation + 4, rotation_plus);
    std::copy(rotation, rotation + 4, rotation_minus);
    std::copy(translation, translation + 3, translation_plus);
    std::copy(translation, translation + 3, translation_minus);
    if (k < 3) {
      double delta[3] = {0, 0, 0};
      delta[k] = kStep;
      ASSERT_TRUE(manifold.Plus(rotation, delta, rotation_plus));
      delta[k] = -kStep;
      ASSERT_TRUE(manifold.Plus(rotation, delta, rotation_minus));
    } else {
      translation_plus[k - 3] += kStep;
      translation_minus[k - 3] -= kStep;
    }
    evaluate(rotation_plus, translation_plus, plus.data(), nullptr, nullptr);
    evaluate(rotation_minus, translation_minus, minus.data(), nullptr, nullptr);
    for (int i = 0; i < num_residuals; ++i) {
      const auto row = static_cast<std::size_t>(i);
      double analytic = 0;
      if (k < 3) {
        for (int j = 0; j < 4; ++j)
          analytic += d_rotation[row * 4 + static_cast<std::size_t>(j)] * plus_jacobian[j * 3 + k];
      } else {
        analytic = d_translation[row * 3 + static_cast<std::size_t>(k - 3)];
      }
      const double numeric = (plus[row] - minus[row]) / (2 * kStep);
      EXPECT_NEAR(analytic, numeric, kTolerance * std::max(1.0, std::abs(numeric)))
          << "residual " << i << ", tangent direction " << k;
    }
  }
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
