#include "solvers/kabsch.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <string>

#include "solvers/common.h"

namespace posevote::solvers {

namespace {

// kDegenerate when the weighted covariance `covariance` of the set called `name` is that of
// coincident or collinear points.
util::Status CheckExtents(const Eigen::Matrix3d& covariance, const char* name, const RigidFitTolerances& tolerances) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen;
  eigen.computeDirect(covariance, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d extents = eigen.eigenvalues().cwiseMax(0.0).cwiseSqrt();  // ascending
  if (!(extents(2) >= tolerances.min_extent_m)) {
    return util::Degenerate(std::string(name) + " points are coincident (RMS extent " + std::to_string(extents(2)) +
                            " m < " + std::to_string(tolerances.min_extent_m) + " m)");
  }
  if (extents(1) < tolerances.collinear_tolerance * extents(2)) {
    return util::Degenerate(std::string(name) + " points are collinear (principal extents " +
                            std::to_string(extents(2)) + " m and " + std::to_string(extents(1)) + " m)");
  }
  return util::Status::Ok();
}

}  // namespace

util::Result<geometry::Rigid3d> FitRigid(const Points3d& source, const Points3d& target, const Eigen::VectorXd& weights,
                                         const RigidFitTolerances& tolerances) {
  const Eigen::Index n = source.rows();
  if (target.rows() != n || weights.size() != n) {
    return util::InvalidArgument("rigid fit needs as many source points, target points and weights (got " +
                                 std::to_string(n) + ", " + std::to_string(target.rows()) + ", " +
                                 std::to_string(weights.size()) + ")");
  }
  double weight_sum = 0;
  int count = 0;
  Eigen::Vector3d source_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_mean = Eigen::Vector3d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = weights(i);
    if (w == 0) continue;
    if (!(w > 0) || !std::isfinite(w))
      return util::InvalidArgument("weight " + std::to_string(i) + " is negative or not finite");
    if (!source.row(i).allFinite() || !target.row(i).allFinite()) {
      return util::InvalidArgument("point pair " + std::to_string(i) + " is not finite");
    }
    source_mean += w * source.row(i).transpose();
    target_mean += w * target.row(i).transpose();
    weight_sum += w;
    ++count;
  }
  if (count < 3) {
    return util::Degenerate("rigid fit needs at least 3 correspondences, got " + std::to_string(count));
  }
  source_mean /= weight_sum;
  target_mean /= weight_sum;

  Eigen::Matrix3d cross = Eigen::Matrix3d::Zero();  // H = Σ w (a − ā)(b − b̄)ᵀ
  Eigen::Matrix3d source_covariance = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d target_covariance = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = weights(i);
    if (w == 0) continue;
    const Eigen::Vector3d a = source.row(i).transpose() - source_mean;
    const Eigen::Vector3d b = target.row(i).transpose() - target_mean;
    cross.noalias() += w * a * b.transpose();
    source_covariance.noalias() += w * a * a.transpose();
    target_covariance.noalias() += w * b * b.transpose();
  }
  PV_RETURN_IF_ERROR(CheckExtents(source_covariance / weight_sum, "source", tolerances));
  PV_RETURN_IF_ERROR(CheckExtents(target_covariance / weight_sum, "target", tolerances));

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d v = svd.matrixV();
  const Eigen::Matrix3d& u = svd.matrixU();
  geometry::Rigid3d fit;
  fit.rotation = v * u.transpose();
  if (fit.rotation.determinant() < 0) {
    v.col(2) = -v.col(2);
    fit.rotation = v * u.transpose();
  }
  fit.translation = target_mean - fit.rotation * source_mean;
  if (!fit.rotation.allFinite() || !fit.translation.allFinite()) {
    return util::Internal("rigid fit produced a non-finite pose");
  }
  return fit;
}


config::OptionsSchema<KabschOptions> KabschSchema() {
  config::OptionsSchema<KabschOptions> s;
  s.Add("weighting", &KabschOptions::weighting)
      .Choices({{"none", KabschWeighting::kNone}, {"spread", KabschWeighting::kSpread}})
      .Help("field weights: none (all 1, as the reference) or spread (1 / (spread² + spread_floor_m²))");
  s.Add("spread_floor_m", &KabschOptions::spread_floor_m)
      .Min(1e-9)
      .Unit("m")
      .Help("added in quadrature to each keypoint's spread so no weight is unbounded");
  s.Add("collinear_tolerance", &KabschOptions::collinear_tolerance)
      .Range(0, 0.5)
      .Help("keypoints are collinear (kDegenerate) when their second principal extent is below this times the largest");
  s.Add("min_extent_m", &KabschOptions::min_extent_m)
      .Min(0)
      .Unit("m")
      .Help("keypoints are coincident (kDegenerate) when their largest RMS extent is below this");
  return s;
}

util::Result<std::unique_ptr<KabschSolver>> KabschSolver::Create(const KabschOptions& options) {
  PV_RETURN_IF_ERROR(KabschSchema().Validate(options, "solver/kabsch"));
  return std::unique_ptr<KabschSolver>(new KabschSolver(options));
}

KabschSolver::KabschSolver(const KabschOptions& options)
    : options_(options), spread_weighting_(options.weighting == KabschWeighting::kSpread) {}

util::Result<geometry::Rigid3d> KabschSolver::Solve(const Points3d& model_points,
                                                    const pipeline::Keypoints& keypoints) const {
  auto fields = UsableFields(model_points, keypoints);
  if (!fields.ok()) return fields.status();
  Eigen::VectorXd weights = Eigen::VectorXd::Zero(model_points.rows());
  if (spread_weighting_) {
    auto spread_weights = SpreadWeights(keypoints, *fields, options_.spread_floor_m);
    if (!spread_weights.ok()) return spread_weights.status();
    for (std::size_t i = 0; i < fields->size(); ++i) weights((*fields)[i]) = (*spread_weights)[i];
  } else {
    for (int f : *fields) weights(f) = 1.0;
  }
  return FitRigid(model_points, keypoints.positions, weights, {options_.collinear_tolerance, options_.min_extent_m});
}

std::vector<std::string> KabschSolver::Requires() const { return {std::string(plugin::capability::kKeypoints)}; }
std::vector<std::string> KabschSolver::Provides() const { return {std::string(plugin::capability::kPose)}; }

}  // namespace posevote::solvers
