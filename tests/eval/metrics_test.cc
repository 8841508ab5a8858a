// Pose-error metrics (eval/metrics.h) with known truth.
#include "posevote/eval/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "posevote/geometry/mesh.h"
#include "posevote/synth/shapes.h"

#include "eval_test_constants.h"

namespace posevote::eval {
namespace {

using geometry::Rigid3d;

using testing::kInf;

Rigid3d RandomPose(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Rigid3d pose;
  pose.rotation =
      Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized().toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.1 * normal(rng), 0.1 * normal(rng), 0.8 + 0.1 * normal(rng));
  return pose;
}

Points3f ModelPoints() {
  return geometry::SampleSurface(synth::MakeLBlock(0.12, 0.08, 0.04, 0.05), 2000, 3).value();
}

TEST(MetricsTest, AddOfIdenticalPosesIsZero) {
  std::mt19937_64 rng(1);
  const Points3f points = ModelPoints();
  const Rigid3d pose = RandomPose(rng);
  EXPECT_EQ(AddError(points, pose, pose), 0.0);
  EXPECT_EQ(AddSError(points, pose, pose), 0.0);
  EXPECT_EQ(AddSErrorBruteForce(points, pose, pose), 0.0);
}

TEST(MetricsTest, AddOfATranslationOffsetIsItsLength) {
  std::mt19937_64 rng(2);
  const Points3f points = ModelPoints();
  const Rigid3d truth = RandomPose(rng);
  Rigid3d estimate = truth;
  const Eigen::Vector3d offset(0.003, -0.004, 0.012);
  estimate.translation += offset;
  // Every point moves by exactly `offset`; the only error is rounding (≈1e-16 m).
  EXPECT_NEAR(AddError(points, estimate, truth), offset.norm(), 1e-12);
  EXPECT_NEAR(TranslationErrorM(estimate.translation, truth.translation), 0.013, 1e-15);
  EXPECT_NEAR(RotationErrorDeg(estimate.rotation, truth.rotation), 0.0, 1e-12);
}

TEST(MetricsTest, AddSNeverExceedsAddAndKdTreeEqualsBruteForce) {
  std::mt19937_64 rng(3);
  const Points3f points = ModelPoints();
  for (int trial = 0; trial < 20; ++trial) {
    const Rigid3d truth = RandomPose(rng);
    Rigid3d estimate = truth;
    // Perturbations from 1 mm / 1° to 10 cm / 90°.
    const double scale = std::pow(10.0, -3 + 2 * trial / 19.0);
    std::normal_distribution<double> normal(0.0, 1.0);
    estimate.translation += scale * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    estimate.rotation = Eigen::AngleAxisd(std::min(1.57, scale * 17),
                                          Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized())
                            .toRotationMatrix() *
                        estimate.rotation;
    const double add = AddError(points, estimate, truth);
    const double adds = AddSError(points, estimate, truth);
    const double brute = AddSErrorBruteForce(points, estimate, truth);
    EXPECT_LE(adds, add) << "trial " << trial;
    // Both take the same minimum of the same squared distances; only the order of the final
    // mean's summation is shared too, so they agree to the last bits.
    EXPECT_NEAR(adds, brute, 1e-15) << "trial " << trial;
    EXPECT_EQ(AddOrAddSError(points, estimate, truth, true), adds);
    EXPECT_EQ(AddOrAddSError(points, estimate, truth, false), add);
  }
}

TEST(MetricsTest, AddSKnownValue) {
  // Model points {0, 1, 3}·x, estimate shifted by 0.9·x to {0.9, 1.9, 3.9}: the nearest
  // estimated point of each ground-truth point is 0.9, 0.9 and 3.9 away by 0.9, 0.1, 0.9.
  Points3f line(3, 3);
  line << 0, 0, 0, 1, 0, 0, 3, 0, 0;
  const Rigid3d truth;
  Rigid3d estimate;
  estimate.translation = Eigen::Vector3d(0.9, 0, 0);
  EXPECT_NEAR(AddSError(line, estimate, truth), 1.9 / 3, 1e-7);
  EXPECT_NEAR(AddSErrorBruteForce(line, estimate, truth), 1.9 / 3, 1e-7);
  EXPECT_NEAR(AddError(line, estimate, truth), 0.9, 1e-15);
}

TEST(MetricsTest, OneAddSIndexServesManyPosesAndDegenerateSets) {
  std::mt19937_64 rng(7);
  const Points3f points = ModelPoints();
  const AddSIndex index(points);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 15; ++trial) {
    const Rigid3d truth = RandomPose(rng);
    // From a close estimate (the tree's bound prunes nearly everything) to an unrelated one.
    Rigid3d estimate = trial < 10 ? truth : RandomPose(rng);
    estimate.translation += 0.002 * trial * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    EXPECT_NEAR(index.Error(estimate, truth), AddSErrorBruteForce(points, estimate, truth), 1e-15) << trial;
    EXPECT_EQ(index.Error(truth, truth), 0.0);
  }
  // Duplicates, a single point, collinear and coplanar sets (median splits of equal values).
  Points3f same(40, 3);
  same.rowwise() = Eigen::RowVector3f(0.1f, 0.2f, 0.3f);
  Points3f line(50, 3), plane(60, 3);
  for (int i = 0; i < 50; ++i) line.row(i) << 0.01f * static_cast<float>(i % 7), 0, 0;
  for (int i = 0; i < 60; ++i) plane.row(i) << 0.01f * static_cast<float>(i % 6), 0.02f * static_cast<float>(i / 6), 0;
  for (const Points3f* set : {&same, &line, &plane}) {
    const AddSIndex degenerate(*set);
    for (int trial = 0; trial < 5; ++trial) {
      const Rigid3d truth = RandomPose(rng), estimate = RandomPose(rng);
      EXPECT_NEAR(degenerate.Error(estimate, truth), AddSErrorBruteForce(*set, estimate, truth), 1e-15);
    }
  }
  const Points3f one = same.topRows(1);
  const Rigid3d a = RandomPose(rng), b = RandomPose(rng);
  EXPECT_NEAR(AddSIndex(one).Error(a, b), AddError(one, a, b), 1e-15);
}

// AddSError keeps the trees of the models it has seen (keyed by content): interleaved models,
// more models than the cache holds, and a model edited in place (same address, same size) must
// all give the brute-force value.
TEST(MetricsTest, OneCallAddSReusesTreesPerModelAndNoticesChangedPoints) {
  std::mt19937_64 rng(8);
  std::vector<Points3f> models;
  for (int m = 0; m < 20; ++m) {
    models.push_back(geometry::SampleSurface(synth::MakeLBlock(0.12, 0.08, 0.04, 0.05), 300 + 7 * m,
                                             static_cast<std::uint64_t>(m))
                         .value());
  }
  for (int round = 0; round < 3; ++round) {
    for (std::size_t m = 0; m < models.size(); m += (round == 1 ? 1 : 3)) {
      const Rigid3d truth = RandomPose(rng);
      Rigid3d estimate = truth;
      estimate.translation += Eigen::Vector3d(0.004, -0.002, 0.003);
      estimate.rotation = Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitY()).toRotationMatrix() * truth.rotation;
      EXPECT_NEAR(AddSError(models[m], estimate, truth), AddSErrorBruteForce(models[m], estimate, truth), 1e-15)
          << "round " << round << " model " << m;
    }
  }
  Points3f& edited = models[0];
  const Rigid3d truth = RandomPose(rng), estimate = RandomPose(rng);
  const double before = AddSError(edited, estimate, truth);
  edited.row(5) += Eigen::RowVector3f(0.3f, -0.2f, 0.1f);  // an outlier: its own nearest point changes
  const double after = AddSError(edited, estimate, truth);
  EXPECT_NE(after, before);
  EXPECT_NEAR(after, AddSErrorBruteForce(edited, estimate, truth), 1e-15);
}

TEST(MetricsTest, AddSOfASymmetryRotationIsZero) {
  // The cylinder's vertices are mapped onto themselves by rotations of 2πk/32 about z: ADD-S is
  // zero up to float rounding of the vertices, while ADD is large.
  const geometry::TriangleMesh cylinder = synth::MakeCylinder(0.04, 0.1, 32, 0.01);
  std::mt19937_64 rng(4);
  const Rigid3d truth = RandomPose(rng);
  for (const int k : {1, 5, 16}) {
    Rigid3d estimate = truth;
    estimate.rotation = truth.rotation * Eigen::AngleAxisd(2 * std::numbers::pi * k / 32, Eigen::Vector3d::UnitZ());
    EXPECT_LT(AddSError(cylinder.vertices, estimate, truth), 1e-7) << "k=" << k;
    EXPECT_GT(AddError(cylinder.vertices, estimate, truth), 0.005) << "k=" << k;
    EXPECT_LT(AddSError(cylinder.vertices, estimate, truth), AddError(cylinder.vertices, estimate, truth));
  }
  // With dense surface samples and an arbitrary angle, ADD-S is about the sampling spacing:
  // 20 000 points on 0.035 m² are √(0.035/20000) ≈ 1.3 mm apart, and the mean nearest-sample
  // distance is below that.
  const Points3f dense = geometry::SampleSurface(cylinder, 20000, 5).value();
  Rigid3d estimate = truth;
  estimate.rotation = truth.rotation * Eigen::AngleAxisd(0.77, Eigen::Vector3d::UnitZ());
  EXPECT_LT(AddSError(dense, estimate, truth), 1.3e-3);
  EXPECT_GT(AddError(dense, estimate, truth), 0.02);
}

TEST(MetricsTest, RotationErrorIsTheAngle) {
  std::mt19937_64 rng(6);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (const double angle_deg : {0.0, 1e-6, 0.5, 30.0, 90.0, 135.0, 179.9, 180.0}) {
    const Eigen::Matrix3d truth = RandomPose(rng).rotation;
    const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Matrix3d estimate =
        Eigen::AngleAxisd(angle_deg * std::numbers::pi / 180, axis).toRotationMatrix() * truth;
    // Double rounding of the matrix products, about 1e-14 rad near 0 and 180°.
    EXPECT_NEAR(RotationErrorDeg(estimate, truth), angle_deg, 1e-9) << angle_deg;
    EXPECT_NEAR(RotationErrorDeg(truth, estimate), angle_deg, 1e-9) << angle_deg;
    // BOP's formula agrees away from its acos precision loss at 0°.
    if (angle_deg > 1) {
      const double bop =
          std::acos(std::clamp(0.5 * ((estimate * truth.transpose()).trace() - 1), -1.0, 1.0)) * 180 / std::numbers::pi;
      EXPECT_NEAR(RotationErrorDeg(estimate, truth), bop, 1e-6);
    }
  }
}

TEST(MetricsTest, DiameterCriterionIsStrict) {
  EXPECT_TRUE(IsCorrectByDiameter(0.0099, 0.1));
  EXPECT_FALSE(IsCorrectByDiameter(0.1 * 0.1, 0.1));
  EXPECT_TRUE(IsCorrectByDiameter(0.019, 0.1, 0.2));
  const std::vector<double> errors = {0.001, 0.02, 0.019999, 0.03, kInf, std::nan("")};
  EXPECT_DOUBLE_EQ(AccuracyBelow(errors, 0.02), 2.0 / 6.0);
  EXPECT_EQ(AccuracyBelow(std::vector<double>(), 0.02), 0.0);
}

// The closed form of docs/references.md §8.4: 100·(0.1·m − Σ_{k<m} d_(k)) / (0.1·n).
double ClosedFormAuc(const std::vector<double>& d, double max = 0.1) {
  const double n = static_cast<double>(d.size());
  std::vector<double> finite;
  for (double x : d) {
    if (x <= max) finite.push_back(x);
  }
  if (finite.empty()) return 0;
  std::sort(finite.begin(), finite.end());
  double sum = 0;
  for (std::size_t k = 0; k + 1 < finite.size(); ++k) sum += finite[k];
  return 100 * (max * static_cast<double>(finite.size()) - sum) / (max * n);
}

TEST(MetricsTest, YcbAucReferenceValues) {
  // The values docs/references.md §8.4 gives for the FFB6D function.
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{0.05}), 100.0, 1e-9);
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{0.02, 0.04}), 90.0, 1e-9);
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{0.01, 0.01, 0.05}), 280.0 / 3.0, 1e-9);
  EXPECT_EQ(YcbVideoAuc(std::vector<double>{0.2, 0.3}), 0.0);
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{kInf, 0.03}), 50.0, 1e-9);
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{0.1}), 100.0, 1e-9);  // exactly 0.1 stays finite
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{std::nan(""), 0.03}), 50.0, 1e-9);
  EXPECT_EQ(YcbVideoAuc(std::vector<double>()), 0.0);
  EXPECT_NEAR(YcbVideoAuc(std::vector<double>{0.0, 0.0}), 100.0, 1e-9);
}

TEST(MetricsTest, YcbAucMatchesTheClosedFormAndANumericalIntegral) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> uniform(0.0, 0.13);
  for (const int n : {1, 2, 7, 50, 400}) {
    std::vector<double> d(static_cast<std::size_t>(n));
    for (double& x : d) x = uniform(rng);
    if (n >= 7) {
      d[3] = d[2];  // a tie
      d[4] = kInf;  // a missed detection
    }
    const double auc = YcbVideoAuc(d);
    EXPECT_NEAR(auc, ClosedFormAuc(d), 1e-9) << "n=" << n;

    // Brute force: VOCap's curve at threshold r is (#{d_j < r} + 1)/n, capped at m/n (the
    // accuracy of the next data point, a right-endpoint step), integrated over [0, 0.1] by the
    // midpoint rule. Each of the ≤ n jumps costs at most one cell: error ≤ 1000·h = 1e-4.
    std::vector<double> sorted = d;
    std::sort(sorted.begin(), sorted.end());
    const auto m = static_cast<double>(std::count_if(d.begin(), d.end(), [](double x) { return x <= 0.1; }));
    const int cells = 1000000;
    const double h = 0.1 / cells;
    double integral = 0;
    double exact_cdf_area = 0;
    for (int i = 0; i < cells; ++i) {
      const double r = (i + 0.5) * h;
      const auto below = static_cast<double>(std::lower_bound(sorted.begin(), sorted.end(), r) - sorted.begin());
      if (m > 0) integral += std::min(below + 1, m) / n * h;
      exact_cdf_area += below / n * h;
    }
    EXPECT_NEAR(auc, 1000 * integral, 2e-4) << "n=" << n;
    // The documented bias against the exact area under the empirical CDF: 100·d_(m)/(0.1·n).
    if (m > 0) {
      const double largest_finite = sorted[static_cast<std::size_t>(m) - 1];
      EXPECT_NEAR(auc - 1000 * exact_cdf_area, 1000 * largest_finite / n, 2e-4) << "n=" << n;
    }
  }
}

}  // namespace
}  // namespace posevote::eval
