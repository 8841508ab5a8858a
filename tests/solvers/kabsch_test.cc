// solver/kabsch against known truth and against Horn's closed-form quaternion method.
#include "solvers/kabsch.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <random>

#include "synthetic.h"

namespace posevote::solvers {
namespace {

using testing::RandomPoints;
using testing::RandomPose;

// Horn's method: the rotation maximising Σ w bᵢ'ᵀ R aᵢ' is the unit quaternion of the largest
// eigenvalue of the 4×4 matrix N built from M = Σ w aᵢ' bᵢ'ᵀ (centred points).
//   B. K. P. Horn, "Closed-form solution of absolute orientation using unit quaternions",
//   JOSA A 4(4), 1987. Independent of the SVD route, and always a proper rotation.
geometry::Rigid3d HornFit(const Points3d& a, const Points3d& b, const Eigen::VectorXd& w) {
  const Eigen::Vector3d ma = (a.transpose() * w) / w.sum();
  const Eigen::Vector3d mb = (b.transpose() * w) / w.sum();
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    m += w(i) * (a.row(i).transpose() - ma) * (b.row(i).transpose() - mb).transpose();
  }
  const double sxx = m(0, 0), sxy = m(0, 1), sxz = m(0, 2), syx = m(1, 0), syy = m(1, 1), syz = m(1, 2), szx = m(2, 0),
               szy = m(2, 1), szz = m(2, 2);
  Eigen::Matrix4d n;
  n << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,  //
      syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,   //
      szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,  //
      sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eigen(n);
  const Eigen::Vector4d q = eigen.eigenvectors().col(3);  // eigenvalues ascending
  geometry::Rigid3d fit;
  fit.rotation = Eigen::Quaterniond(q(0), q(1), q(2), q(3)).normalized().toRotationMatrix();
  fit.translation = mb - fit.rotation * ma;
  return fit;
}

pipeline::Keypoints KeypointsAt(const Points3d& positions) {
  pipeline::Keypoints keypoints;
  keypoints.positions = positions;
  keypoints.field_status.assign(static_cast<std::size_t>(positions.rows()), util::Status::Ok());
  return keypoints;
}

double MaxAbs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }

TEST(KabschTest, RecoversPoseWithoutNoise) {
  std::mt19937 rng(11);
  const auto solver = KabschSolver::Create({}).value();
  for (int trial = 0; trial < 50; ++trial) {
    const int count = 3 + trial % 10;
    const Points3d model = RandomPoints(count, {0.1, 0.08, 0.05}, rng);
    const geometry::Rigid3d truth = RandomPose(rng);
    const auto fit = solver->Solve(model, KeypointsAt(truth.Apply(model)));
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    // Exact data: only rounding remains (~1e-15 relative); 1e-9 leaves ample room.
    EXPECT_LT(MaxAbs(fit->rotation - truth.rotation), 1e-9) << "trial " << trial;
    EXPECT_LT(MaxAbs(fit->translation - truth.translation), 1e-9) << "trial " << trial;
    EXPECT_NEAR(fit->rotation.determinant(), 1.0, 1e-12);
  }
}

TEST(KabschTest, MatchesHornWithNoiseAndWeights) {
  std::mt19937 rng(12);
  std::normal_distribution<double> noise(0.0, 0.003);
  std::uniform_real_distribution<double> weight(0.1, 2.0);
  for (int trial = 0; trial < 30; ++trial) {
    const int count = 9;
    const Points3d model = RandomPoints(count, {0.1, 0.08, 0.05}, rng);
    Points3d observed = RandomPose(rng).Apply(model);
    for (Eigen::Index i = 0; i < observed.rows(); ++i)
      observed.row(i) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
    Eigen::VectorXd weights(count);
    for (int i = 0; i < count; ++i) weights(i) = trial % 2 == 0 ? 1.0 : weight(rng);
    const auto fit = FitRigid(model, observed, weights);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    const geometry::Rigid3d horn = HornFit(model, observed, weights);
    // Both are the unique minimiser of a well-conditioned problem; they differ by rounding of
    // two different eigen/singular solvers (~1e-13 here).
    EXPECT_LT(MaxAbs(fit->rotation - horn.rotation), 1e-9) << "trial " << trial;
    EXPECT_LT(MaxAbs(fit->translation - horn.translation), 1e-9) << "trial " << trial;
  }
}

// Observed points that are a mirror image of the model: the best orthogonal matrix is a
// reflection (det −1), so the unfixed R = V Uᵀ would be improper.
TEST(KabschTest, ReflectionIsFixed) {
  std::mt19937 rng(13);
  const Points3d model = RandomPoints(9, {0.1, 0.08, 0.05}, rng);
  Points3d observed = RandomPose(rng).Apply(model);
  const Eigen::RowVector3d mean = observed.colwise().mean();
  observed.col(0) = 2 * mean(0) - observed.col(0).array();  // mirror x about the centroid

  const Eigen::RowVector3d model_mean = model.colwise().mean();
  const Eigen::Matrix3d h = (model.rowwise() - model_mean).transpose() * (observed.rowwise() - mean);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  ASSERT_LT((svd.matrixV() * svd.matrixU().transpose()).determinant(), 0) << "the case must need the fix";

  const auto fit = KabschSolver::Create({}).value()->Solve(model, KeypointsAt(observed));
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_NEAR(fit->rotation.determinant(), 1.0, 1e-12);
  EXPECT_LT(MaxAbs(fit->rotation.transpose() * fit->rotation - Eigen::Matrix3d::Identity()), 1e-12);
  const geometry::Rigid3d horn = HornFit(model, observed, Eigen::VectorXd::Ones(9));
  EXPECT_LT(MaxAbs(fit->rotation - horn.rotation), 1e-9);
  EXPECT_LT(MaxAbs(fit->translation - horn.translation), 1e-9);
}

// Coplanar points: H has rank 2, the third singular vectors have an arbitrary sign, and the
// fix picks the proper rotation. Exact recovery either way.
TEST(KabschTest, CoplanarPointsRecoverPose) {
  std::mt19937 rng(14);
  const auto solver = KabschSolver::Create({}).value();
  int needed_fix = 0;
  for (int trial = 0; trial < 40; ++trial) {
    Points3d model = RandomPoints(3 + trial % 4, {0.1, 0.08, 0.05}, rng);
    model.col(2).setZero();
    const geometry::Rigid3d truth = RandomPose(rng);
    const Points3d observed = truth.Apply(model);
    const Eigen::Matrix3d h =
        (model.rowwise() - model.colwise().mean()).transpose() * (observed.rowwise() - observed.colwise().mean());
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) ++needed_fix;
    const auto fit = solver->Solve(model, KeypointsAt(observed));
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    EXPECT_LT(MaxAbs(fit->rotation - truth.rotation), 1e-9) << "trial " << trial;
    EXPECT_LT(MaxAbs(fit->translation - truth.translation), 1e-9) << "trial " << trial;
  }
  EXPECT_GT(needed_fix, 0) << "no coplanar trial exercised the reflection fix";
}

TEST(KabschTest, TooFewPointsAreDegenerate) {
  const auto solver = KabschSolver::Create({}).value();
  for (int count : {0, 1, 2}) {
    const Points3d model = Points3d::Random(count, 3);
    const auto fit = solver->Solve(model, KeypointsAt(model));
    ASSERT_FALSE(fit.ok());
    EXPECT_EQ(fit.status().code(), util::StatusCode::kDegenerate) << fit.status().ToString();
  }
}

TEST(KabschTest, CollinearAndCoincidentPointsAreDegenerate) {
  std::mt19937 rng(15);
  const auto solver = KabschSolver::Create({}).value();
  const geometry::Rigid3d truth = RandomPose(rng);
  Points3d line(6, 3);
  for (int i = 0; i < 6; ++i)
    line.row(i) = (Eigen::Vector3d(0.01, 0.02, -0.01) + 0.02 * i * Eigen::Vector3d(1, 2, 3).normalized()).transpose();
  const Points3d coincident = Points3d::Constant(5, 3, 0.03);
  const Points3d good = RandomPoints(6, {0.1, 0.08, 0.05}, rng);
  struct Case {
    const char* name;
    Points3d model, observed;
  };
  const Case cases[] = {
      {"collinear", line, truth.Apply(line)},
      {"coincident", coincident, truth.Apply(coincident)},
      {"collinear keypoints only", good, line},
      {"coincident keypoints only", Points3d(RandomPoints(5, {0.1, 0.08, 0.05}, rng)), coincident},
  };
  for (const Case& c : cases) {
    const auto fit = solver->Solve(c.model, KeypointsAt(c.observed));
    ASSERT_FALSE(fit.ok()) << c.name;
    EXPECT_EQ(fit.status().code(), util::StatusCode::kDegenerate) << c.name << ": " << fit.status().ToString();
  }
}

TEST(KabschTest, FieldsThatAreNotOkAreLeftOut) {
  std::mt19937 rng(16);
  const Points3d model = RandomPoints(9, {0.1, 0.08, 0.05}, rng);
  const geometry::Rigid3d truth = RandomPose(rng);
  pipeline::Keypoints keypoints = KeypointsAt(truth.Apply(model));
  keypoints.positions.row(2).setConstant(std::numeric_limits<double>::quiet_NaN());
  keypoints.positions.row(7) += Eigen::RowVector3d(0.5, -0.3, 0.2);
  keypoints.field_status[2] = util::Degenerate("parallel lines");
  keypoints.field_status[7] = util::Degenerate("no inliers");
  const auto fit = KabschSolver::Create({}).value()->Solve(model, keypoints);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_LT(MaxAbs(fit->rotation - truth.rotation), 1e-9);
  EXPECT_LT(MaxAbs(fit->translation - truth.translation), 1e-9);

  for (int f = 0; f < 7; ++f) keypoints.field_status[static_cast<std::size_t>(f)] = util::Degenerate("gone");
  const auto too_few = KabschSolver::Create({}).value()->Solve(model, keypoints);
  ASSERT_FALSE(too_few.ok());
  EXPECT_EQ(too_few.status().code(), util::StatusCode::kDegenerate);
}

TEST(KabschTest, SpreadWeightingDownweighsUncertainFields) {
  std::mt19937 rng(17);
  const Points3d model = RandomPoints(9, {0.1, 0.08, 0.05}, rng);
  const geometry::Rigid3d truth = RandomPose(rng);
  pipeline::Keypoints keypoints = KeypointsAt(truth.Apply(model));
  keypoints.spread_m.assign(9, 0.002);
  keypoints.positions.row(4) += Eigen::RowVector3d(0.03, 0.0, -0.02);  // a bad vote that knows it is bad
  keypoints.spread_m[4] = 0.05;

  KabschOptions spread_options;
  spread_options.weighting = KabschWeighting::kSpread;
  const auto plain = KabschSolver::Create({}).value()->Solve(model, keypoints);
  const auto weighted = KabschSolver::Create(spread_options).value()->Solve(model, keypoints);
  ASSERT_TRUE(plain.ok() && weighted.ok());
  EXPECT_LT(testing::TranslationError(*weighted, truth), 0.1 * testing::TranslationError(*plain, truth));
  EXPECT_LT(testing::RotationError(*weighted, truth), 0.1 * testing::RotationError(*plain, truth));

  // The weights are 1 / (s² + floor²): the same fit as FitRigid with those weights.
  Eigen::VectorXd weights(9);
  for (int f = 0; f < 9; ++f) weights(f) = 1.0 / (std::pow(keypoints.spread_m[static_cast<std::size_t>(f)], 2) + 1e-6);
  const auto direct = FitRigid(model, keypoints.positions, weights);
  ASSERT_TRUE(direct.ok());
  EXPECT_LT(MaxAbs(weighted->rotation - direct->rotation), 1e-12);

  // Without spreads, the covariances' traces give the same weights (trace = 3 s²).
  pipeline::Keypoints with_covariances = keypoints;
  with_covariances.spread_m.clear();
  for (double s : keypoints.spread_m) with_covariances.covariances.push_back(s * s * Eigen::Matrix3d::Identity());
  const auto from_covariances = KabschSolver::Create(spread_options).value()->Solve(model, with_covariances);
  ASSERT_TRUE(from_covariances.ok());
  EXPECT_LT(MaxAbs(from_covariances->rotation - weighted->rotation), 1e-12);

  with_covariances.covariances.clear();
  const auto missing = KabschSolver::Create(spread_options).value()->Solve(model, with_covariances);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), util::StatusCode::kFailedPrecondition);
}

TEST(KabschTest, BadInputIsAStatusNotAPose) {
  std::mt19937 rng(18);
  const Points3d model = RandomPoints(9, {0.1, 0.08, 0.05}, rng);
  pipeline::Keypoints keypoints = KeypointsAt(model);
  const auto solver = KabschSolver::Create({}).value();

  pipeline::Keypoints with_nan = keypoints;
  with_nan.positions(3, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(solver->Solve(model, with_nan).status().code(), util::StatusCode::kInvalidArgument);

  Points3d model_with_inf = model;
  model_with_inf(0, 0) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(solver->Solve(model_with_inf, keypoints).status().code(), util::StatusCode::kInvalidArgument);

  EXPECT_EQ(solver->Solve(model.topRows(8), keypoints).status().code(), util::StatusCode::kInvalidArgument);
  pipeline::Keypoints short_status = keypoints;
  short_status.field_status.pop_back();
  EXPECT_EQ(solver->Solve(model, short_status).status().code(), util::StatusCode::kInvalidArgument);

  KabschOptions bad;
  bad.collinear_tolerance = 0.75;
  const auto bad_options = KabschSolver::Create(bad);
  EXPECT_EQ(bad_options.status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad_options.status().message(),
            "solver/kabsch.collinear_tolerance: 0.75 is out of range: expected a value in [0, 0.5]");

  Eigen::VectorXd weights = Eigen::VectorXd::Ones(9);
  weights(1) = -1;
  EXPECT_EQ(FitRigid(model, model, weights).status().code(), util::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace posevote::solvers
