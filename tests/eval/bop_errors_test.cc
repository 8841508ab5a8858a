// BOP'19 pose errors (eval/bop_errors.h): symmetry sets, MSSD and MSPD against brute force and
// closed forms, VSD on hand-made and rendered depth maps with known answers, the shortcuts.
#include "posevote/eval/bop_errors.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "posevote/geometry/mesh.h"
#include "posevote/render/rasterizer.h"
#include "posevote/synth/shapes.h"

namespace posevote::eval {
namespace {

using geometry::Rigid3d;

Rigid3d RandomPoseNear(std::mt19937_64& rng, double z = 0.6) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Rigid3d pose;
  pose.rotation =
      Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized().toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.05 * normal(rng), 0.05 * normal(rng), z + 0.05 * normal(rng));
  return pose;
}

Rigid3d Rotation(double angle, const Eigen::Vector3d& axis) {
  Rigid3d r;
  r.rotation = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  return r;
}

io::BopModelInfo CylinderInfo() {
  io::BopModelInfo info;
  info.diameter_m = 0.08;
  Rigid3d flip = Rotation(std::numbers::pi, Eigen::Vector3d::UnitX());
  flip.rotation = flip.rotation.array().round().matrix();
  info.symmetries_discrete = {flip};
  info.symmetries_continuous = {{Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 0.01)}};
  return info;
}

const geometry::CameraIntrinsics kCamera{180.0, 185.0, 80.5, 60.25, 160, 120};

TEST(SymmetryTransformationsTest, IdentityDiscreteAndDiscretisedContinuous) {
  io::BopModelInfo none;
  ASSERT_EQ(SymmetryTransformations(none).size(), 1u);
  EXPECT_EQ(SymmetryTransformations(none)[0].rotation, Eigen::Matrix3d::Identity());

  io::BopModelInfo discrete;
  discrete.symmetries_discrete = {Rotation(std::numbers::pi, Eigen::Vector3d::UnitZ()),
                                  Rotation(std::numbers::pi, Eigen::Vector3d::UnitX())};
  discrete.symmetries_discrete[1].translation = Eigen::Vector3d(0, 0, 0.005);
  const auto d = SymmetryTransformations(discrete);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_TRUE(d[2].translation.isApprox(Eigen::Vector3d(0, 0, 0.005)));

  // ceil(π / 0.01) = 315 steps per continuous symmetry, composed with identity and the flip.
  const io::BopModelInfo info = CylinderInfo();
  const auto s = SymmetryTransformations(info);
  ASSERT_EQ(s.size(), 2u * 315u);
  EXPECT_EQ(s[0].rotation, Eigen::Matrix3d::Identity());
  EXPECT_EQ(s[0].translation, Eigen::Vector3d::Zero());
  const double step = 2 * std::numbers::pi / 315;
  const Eigen::Vector3d offset(0, 0, 0.01);
  for (int k : {1, 100, 314}) {
    const Eigen::Matrix3d rk = Eigen::AngleAxisd(k * step, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    // s[k] = (R_k, o − R_k o); s[315 + k] = R_k ∘ flip.
    EXPECT_TRUE(s[k].rotation.isApprox(rk, 1e-12)) << k;
    EXPECT_TRUE(s[k].translation.isApprox(offset - rk * offset, 1e-12) || (offset - rk * offset).norm() < 1e-15);
    const Rigid3d& flip = info.symmetries_discrete[0];
    EXPECT_TRUE(s[315 + k].rotation.isApprox(rk * flip.rotation, 1e-12)) << k;
    EXPECT_LT((s[315 + k].translation - (rk * flip.translation + offset - rk * offset)).norm(), 1e-15);
  }
  // A coarser step: ceil(π / 0.5) = 7.
  EXPECT_EQ(SymmetryTransformations(info, 0.5).size(), 14u);
}

TEST(MssdMspdTest, EqualBruteForceOverSymmetries) {
  std::mt19937_64 rng(11);
  const Points3f points = geometry::SampleSurface(synth::MakeCylinder(0.03, 0.06, 32), 300, 5).value();
  const std::vector<Rigid3d> symmetries = SymmetryTransformations(CylinderInfo(), 0.05);
  for (int trial = 0; trial < 12; ++trial) {
    const Rigid3d truth = RandomPoseNear(rng);
    Rigid3d estimate = truth;
    if (trial % 3 != 0) estimate = RandomPoseNear(rng);  // far
    std::normal_distribution<double> normal(0.0, 0.01);
    estimate.translation += Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    // Tolerance: the fast path composes truth·sym once; brute force applies sym then truth.
    EXPECT_NEAR(MssdError(points, estimate, truth, symmetries),
                MssdErrorBruteForce(points, estimate, truth, symmetries), 1e-12)
        << trial;
    EXPECT_NEAR(MspdError(points, estimate, truth, symmetries, kCamera),
                MspdErrorBruteForce(points, estimate, truth, symmetries, kCamera), 1e-9)
        << trial;
  }
}

TEST(MssdMspdTest, ClosedForms) {
  std::mt19937_64 rng(12);
  const Points3f points = geometry::SampleSurface(synth::MakeLBlock(0.1, 0.06, 0.03, 0.04), 500, 6).value();
  const std::vector<Rigid3d> identity = {Rigid3d()};
  const Rigid3d truth = RandomPoseNear(rng);
  // A pure translation moves every point by Δ: MSSD = ‖Δ‖.
  Rigid3d shifted = truth;
  const Eigen::Vector3d delta(0.004, -0.003, 0.012);
  shifted.translation += delta;
  EXPECT_NEAR(MssdError(points, shifted, truth, identity), delta.norm(), 1e-12);
  // A shift parallel to the image plane at the depth Z of every point... not constant in 2D; use
  // a lateral shift of a point set in one plane Z = const: MSPD = fx·|Δx|/Z exactly.
  Points3f plane(4, 3);
  plane << -0.02f, -0.01f, 0, 0.02f, -0.01f, 0, 0.02f, 0.01f, 0, -0.02f, 0.01f, 0;
  Rigid3d front;
  front.translation = Eigen::Vector3d(0, 0, 0.5);
  Rigid3d lateral = front;
  lateral.translation.x() += 0.01;
  EXPECT_NEAR(MspdError(plane, lateral, front, identity, kCamera), kCamera.fx * 0.01 / 0.5, 1e-9);

  // The estimate rotated about the symmetry axis by an exact step of the set: 0. Between steps:
  // at most the chord a point at radius r travels over half a step, 2·r·sin(step/4).
  const Points3f cylinder = geometry::SampleSurface(synth::MakeCylinder(0.03, 0.06, 64), 400, 7).value();
  const io::BopModelInfo info = CylinderInfo();
  const std::vector<Rigid3d> symmetries = SymmetryTransformations(info);
  const double step = 2 * std::numbers::pi / 315;
  for (double angle : {7 * step, 100.5 * step, 0.3 * step}) {
    // Rotation about the axis through the offset: obj_from_obj = (R, o − R·o).
    Rigid3d sym = Rotation(angle, Eigen::Vector3d::UnitZ());
    sym.translation = info.symmetries_continuous[0].offset_m - sym.rotation * info.symmetries_continuous[0].offset_m;
    const Rigid3d estimate = truth * sym;
    const double mssd = MssdError(cylinder, estimate, truth, symmetries);
    double radius = 0;
    for (int i = 0; i < cylinder.rows(); ++i)
      radius = std::max(radius, cylinder.row(i).head<2>().cast<double>().norm());
    const double offset_steps = std::abs(angle / step - std::round(angle / step));
    EXPECT_LE(mssd, 2 * radius * std::sin(offset_steps * step / 2) + 1e-12) << angle;
    if (offset_steps == 0) {
      EXPECT_LT(mssd, 1e-12);
    }
    // Without the symmetry set it is the full displacement of the farthest point.
    EXPECT_GT(MssdError(cylinder, estimate, truth, std::vector<Rigid3d>{Rigid3d()}), mssd - 1e-15);
  }
}

// Depth images with one row of pixels; a huge focal length makes the distance equal the depth.
struct Row {
  std::vector<float> test, est, gt;
};
cv::Mat ToMat(const std::vector<float>& values) {
  cv::Mat m(1, static_cast<int>(values.size()), CV_32FC1);
  for (std::size_t i = 0; i < values.size(); ++i) m.at<float>(0, static_cast<int>(i)) = values[i];
  return m.clone();
}

TEST(VsdTest, HandMadeDepthMaps) {
  // δ = 15 mm, diameter 1 m, so τ is in metres. Per pixel (test, estimate, truth):
  Row row;
  auto add = [&](float test, float est, float gt) {
    row.test.push_back(test);
    row.est.push_back(est);
    row.gt.push_back(gt);
  };
  add(1.0f, 1.0f, 1.0f);   // both visible, d = 0
  add(1.0f, 1.17f, 1.0f);  // est behind the test surface, but V_gt ∧ est > 0: both, d = 0.17
  add(1.0f, 0.0f, 1.0f);   // GT only                                  → U \ I
  add(1.0f, 1.0f, 0.0f);   // estimate only, visible                   → U \ I
  add(0.5f, 1.0f, 1.0f);   // occluded by a nearer surface: neither    → not in U
  add(0.0f, 1.0f, 1.0f);   // no test depth counts as visible: both, d = 0
  add(1.0f, 0.8f, 0.0f);   // estimate in front of the test surface    → U \ I
  add(1.0f, 1.3f, 0.0f);   // estimate hidden behind the test surface  → not in U
  add(1.0f, 1.07f, 1.0f);  // both, d = 0.07
  add(1.0f, 0.0f, 0.0f);   // nothing
  const geometry::CameraIntrinsics camera{1e12, 1e12, 0, 0, static_cast<int>(row.test.size()), 1};
  const std::vector<double> e = VsdFromDepth(ToMat(row.test), ToMat(row.est), ToMat(row.gt), camera, 1.0);
  // |U| = 7, |I| = 4; costs: τ = 0.05 → 2 (0.17, 0.07); τ = 0.10, 0.15 → 1; τ ≥ 0.20 → 0.
  ASSERT_EQ(e.size(), 10u);
  EXPECT_DOUBLE_EQ(e[0], 5.0 / 7);
  EXPECT_DOUBLE_EQ(e[1], 4.0 / 7);
  EXPECT_DOUBLE_EQ(e[2], 4.0 / 7);
  for (std::size_t k = 3; k < 10; ++k) EXPECT_DOUBLE_EQ(e[k], 3.0 / 7) << k;

  // Not normalised: τ in metres, diameter ignored.
  VsdOptions metres;
  metres.normalized_by_diameter = false;
  metres.taus = {0.1};
  EXPECT_DOUBLE_EQ(VsdFromDepth(ToMat(row.test), ToMat(row.est), ToMat(row.gt), camera, 123.0, metres)[0], 4.0 / 7);
  // Normalised by a diameter of 2: d/2 = 0.085 and 0.035 → τ = 0.05: one cost.
  EXPECT_DOUBLE_EQ(VsdFromDepth(ToMat(row.test), ToMat(row.est), ToMat(row.gt), camera, 2.0)[0], 4.0 / 7);
  // An empty union: 1 for every τ.
  const cv::Mat zeros = cv::Mat::zeros(1, 4, CV_32FC1);
  const geometry::CameraIntrinsics small{1e12, 1e12, 0, 0, 4, 1};
  for (double v : VsdFromDepth(zeros, zeros, zeros, small, 1.0)) EXPECT_EQ(v, 1.0);
  // δ decides visibility: with δ = 0.6 the occluded pixel (GT and estimate 0.5 behind the test
  // surface) is visible in both, the hidden estimate pixel (1.3 vs 1.0) in the estimate:
  // |U| = 9, |I| = 5, and no d reaches τ = 0.5.
  VsdOptions wide;
  wide.delta_m = 0.6;
  wide.taus = {0.5};
  EXPECT_DOUBLE_EQ(VsdFromDepth(ToMat(row.test), ToMat(row.est), ToMat(row.gt), camera, 1.0, wide)[0], 4.0 / 9);
}

TEST(VsdTest, DistanceImageIsTheRayLength) {
  const geometry::CameraIntrinsics camera{100, 120, 3.5, 2, 8, 6};
  cv::Mat depth = cv::Mat::zeros(6, 8, CV_32FC1);
  depth.at<float>(5, 7) = 2.0f;
  depth.at<float>(2, 3) = 1.5f;
  const cv::Mat distance = DepthToDistance(depth, camera);
  EXPECT_DOUBLE_EQ(distance.at<double>(5, 7), 2.0 * std::sqrt(std::pow(3.5 / 100, 2) + std::pow(3.0 / 120, 2) + 1));
  EXPECT_DOUBLE_EQ(distance.at<double>(2, 3), 1.5 * std::sqrt(std::pow(0.5 / 100, 2) + 1));
  EXPECT_EQ(distance.at<double>(0, 0), 0.0);
}

TEST(VsdTest, RenderedPlaneShiftedInDepth) {
  // A 2 m × 2 m plate 1 m away fills the 64×48 image (the rays leave the axis by ≤ 1.2 %), so
  // U = I = every pixel and d = shift × ray factor ∈ [shift, 1.02·shift].
  const geometry::CameraIntrinsics camera{200, 200, 31.5, 23.5, 64, 48};
  const geometry::TriangleMesh plate = synth::MakeBox(2.0, 2.0, 0.01);
  Rigid3d truth;
  truth.translation = Eigen::Vector3d(0, 0, 1.0);
  const cv::Mat test = render::RenderDepth(plate, truth, camera).value();
  ASSERT_EQ(cv::countNonZero(test > 0), 64 * 48);
  const double diameter = 0.2;
  for (const auto& [shift, expected] :
       std::vector<std::pair<double, std::vector<double>>>{{0.014, {1, 0, 0, 0, 0, 0, 0, 0, 0, 0}},
                                                           {0.024, {1, 1, 0, 0, 0, 0, 0, 0, 0, 0}},
                                                           {0.062, {1, 1, 1, 1, 1, 1, 0, 0, 0, 0}}}) {
    Rigid3d estimate = truth;
    estimate.translation.z() += shift;
    const std::vector<double> e = VsdError(plate, estimate, truth, test, camera, diameter).value();
    for (std::size_t k = 0; k < expected.size(); ++k) EXPECT_EQ(e[k], expected[k]) << shift << " τ#" << k;
  }
  // Disjoint silhouettes (a small object moved out of its own footprint): every e_τ = 1.
  const geometry::TriangleMesh box = synth::MakeBox(0.05, 0.05, 0.05);
  Rigid3d near = truth, aside = truth;
  near.translation.z() = 0.8;
  aside.translation = Eigen::Vector3d(0.15, 0, 0.8);
  const cv::Mat scene = render::RenderDepth(box, near, camera).value();
  const std::vector<double> disjoint = VsdError(box, aside, near, scene, camera, 0.0866).value();
  for (double v : disjoint) EXPECT_EQ(v, 1.0);
  EXPECT_FALSE(SphereProjectionsOverlap(aside.translation, near.translation, 0.5 * 0.0866));
  // A depth image of the wrong size is refused.
  EXPECT_FALSE(VsdError(box, aside, near, cv::Mat::zeros(10, 10, CV_32FC1), camera, 0.0866).ok());
}

TEST(ShortcutsTest, SpheresAndTheirProjections) {
  EXPECT_TRUE(SpheresOverlap({0, 0, 1}, {0.099, 0, 1}, 0.1));
  EXPECT_FALSE(SpheresOverlap({0, 0, 1}, {0.1, 0, 1}, 0.1));  // strict
  // Same depth 1: centres project 0.2 apart; overlap iff 0.2 < 2·radius.
  EXPECT_TRUE(SphereProjectionsOverlap({0.1, 0, 1}, {-0.1, 0, 1}, 0.11));
  EXPECT_FALSE(SphereProjectionsOverlap({0.1, 0, 1}, {-0.1, 0, 1}, 0.1));
  // Depths 1 and 2: projections 0.1 and 0.05 (0.05 apart), limit r·(1 + 0.5).
  EXPECT_TRUE(SphereProjectionsOverlap({0.1, 0, 1}, {0.1, 0, 2}, 0.034));
  EXPECT_FALSE(SphereProjectionsOverlap({0.1, 0, 1}, {0.1, 0, 2}, 0.033));
  EXPECT_FALSE(SphereProjectionsOverlap({0, 0, 0}, {0, 0, 1}, 10.0));
  EXPECT_EQ(BopMspdScale(640), 1.0);
  EXPECT_EQ(BopMspdScale(160), 4.0);
}

}  // namespace
}  // namespace posevote::eval

namespace posevote::eval {
namespace {

// proj (bop_toolkit pose_error.proj): the mean 2D distance of the projected model points,
// against a direct computation of each point's projection.
TEST(ProjTest, MeanProjectedDistanceAgainstADirectComputation) {
  std::mt19937_64 rng(21);
  const Points3f points = geometry::SampleSurface(synth::MakeLBlock(0.1, 0.06, 0.03, 0.04), 400, 7).value();
  for (int trial = 0; trial < 8; ++trial) {
    const geometry::Rigid3d truth = RandomPoseNear(rng);
    geometry::Rigid3d estimate = RandomPoseNear(rng);
    if (trial == 0) estimate = truth;
    double sum = 0;
    for (int i = 0; i < points.rows(); ++i) {
      const Eigen::Vector3d p = points.row(i).cast<double>().transpose();
      const Eigen::Vector3d e = estimate.rotation * p + estimate.translation;
      const Eigen::Vector3d g = truth.rotation * p + truth.translation;
      const Eigen::Vector2d ue(kCamera.fx * e.x() / e.z() + kCamera.cx, kCamera.fy * e.y() / e.z() + kCamera.cy);
      const Eigen::Vector2d ug(kCamera.fx * g.x() / g.z() + kCamera.cx, kCamera.fy * g.y() / g.z() + kCamera.cy);
      sum += (ue - ug).norm();
    }
    EXPECT_NEAR(ProjError(points, estimate, truth, kCamera), sum / static_cast<double>(points.rows()), 1e-9) << trial;
  }
  // A lateral shift Δx of a plane at depth Z moves every projection by fx·Δx/Z.
  Points3f plane(4, 3);
  plane << -0.02f, -0.01f, 0, 0.02f, -0.01f, 0, 0.02f, 0.01f, 0, -0.02f, 0.01f, 0;
  geometry::Rigid3d front;
  front.translation = Eigen::Vector3d(0, 0, 0.5);
  geometry::Rigid3d lateral = front;
  lateral.translation.x() += 0.002;
  EXPECT_NEAR(ProjError(plane, lateral, front, kCamera), kCamera.fx * 0.002 / 0.5, 1e-9);
}

}  // namespace
}  // namespace posevote::eval
