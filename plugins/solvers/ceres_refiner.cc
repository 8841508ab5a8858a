#include "solvers/ceres_refiner.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "posevote/geometry/kdtree.h"
#include "solvers/common.h"
#include "solvers/normals.h"
#include "solvers/residuals.h"

namespace posevote::solvers {

namespace {

// Stopping rules of each Ceres solve (Ceres' defaults, stated here so they do not drift with
// Ceres versions). Enough for 1e-9 on noise-free problems, where Gauss–Newton converges
// quadratically and the parameter tolerance ends it; max_iterations caps the cost.
constexpr double kFunctionTolerance = 1e-6;
constexpr double kGradientTolerance = 1e-10;
constexpr double kParameterTolerance = 1e-8;
// An outer iteration whose solve moved the pose by less than this (rad and m) ends the loop:
// the next correspondence search would find the same pairs.
constexpr double kOuterStepTolerance = 1e-10;

// The data of one keypoint residual (KeypointCost).
struct KeypointResidual {
  Eigen::Vector3d model;
  Eigen::Vector3d observed;
  Eigen::Matrix3d sqrt_information;
};

// A robust loss of the configured kind, scaled by `weight` (null for none with weight 1). The
// caller owns it (the problems are built with DO_NOT_TAKE_OWNERSHIP for losses) and keeps it
// alive while a problem uses it.
std::unique_ptr<ceres::LossFunction> MakeLoss(CeresLoss kind, double scale_m, double weight) {
  std::unique_ptr<ceres::LossFunction> loss;
  if (kind == CeresLoss::kHuber) loss = std::make_unique<ceres::HuberLoss>(scale_m);
  if (kind == CeresLoss::kCauchy) loss = std::make_unique<ceres::CauchyLoss>(scale_m);
  if (weight == 1.0) return loss;
  return std::make_unique<ceres::ScaledLoss>(loss.release(), weight, ceres::TAKE_OWNERSHIP);
}

// The keypoint residuals of the usable fields, whitened as the header describes.
util::Result<std::vector<KeypointResidual>> KeypointResiduals(const Points3d& model_points,
                                                              const pipeline::Keypoints& keypoints,
                                                              const CeresRefinerOptions& options) {
  auto fields = UsableFields(model_points, keypoints);
  if (!fields.ok()) return fields.status();
  const bool whiten = options.use_covariance && !keypoints.covariances.empty();
  if (whiten && keypoints.covariances.size() != static_cast<std::size_t>(model_points.rows())) {
    return util::InvalidArgument("keypoints have " + std::to_string(keypoints.covariances.size()) +
                                 " covariances for " + std::to_string(model_points.rows()) + " fields");
  }
  std::vector<KeypointResidual> residuals;
  std::vector<double> sigmas;
  residuals.reserve(fields->size());
  for (int f : *fields) {
    KeypointResidual r{model_points.row(f).transpose(), keypoints.positions.row(f).transpose(),
                       Eigen::Matrix3d::Identity()};
    if (whiten) {
      const Eigen::Matrix3d& covariance = keypoints.covariances[static_cast<std::size_t>(f)];
      const Eigen::Matrix3d regularised = 0.5 * (covariance + covariance.transpose()) + options.covariance_floor_m *
                                                                                            options.covariance_floor_m *
                                                                                            Eigen::Matrix3d::Identity();
      const Eigen::LLT<Eigen::Matrix3d> cholesky(regularised);
      if (!covariance.allFinite() || cholesky.info() != Eigen::Success) {
        return util::InvalidArgument("covariance of field " + std::to_string(f) +
                                     " is not finite and positive semi-definite");
      }
      r.sqrt_information = cholesky.matrixL().solve(Eigen::Matrix3d::Identity());
      sigmas.push_back(std::sqrt(regularised.trace() / 3.0));
    }
    residuals.push_back(r);
  }
  if (!sigmas.empty()) {
    const auto middle = sigmas.begin() + static_cast<std::ptrdiff_t>(sigmas.size() / 2);
    std::nth_element(sigmas.begin(), middle, sigmas.end());
    for (KeypointResidual& r : residuals) r.sqrt_information *= *middle;
  }
  return residuals;
}

// What point-to-plane matching needs: observed points (camera frame) and the model surface.
struct SurfaceData {
  std::vector<Eigen::Vector3d> observed;
  Points3f normals;
  std::unique_ptr<geometry::KdTree<float>> vertices;
};

util::Result<SurfaceData> PrepareSurface(const pipeline::RefineInput& input, const CeresRefinerOptions& options) {
  if (input.votes == nullptr)
    return util::FailedPrecondition("point_to_plane needs RefineInput::votes (observed points)");
  if (input.model == nullptr)
    return util::FailedPrecondition("point_to_plane needs RefineInput::model (model surface)");
  const Eigen::Map<const Points3f> points = input.votes->PointsMatrix();
  if (!points.allFinite()) return util::InvalidArgument("observed object points are not all finite");
  SurfaceData surface;
  auto normals = ModelNormals(*input.model, options.normal_neighbours);
  if (!normals.ok()) return normals.status();
  surface.normals = std::move(normals).value();
  surface.vertices = std::make_unique<geometry::KdTree<float>>(input.model->vertices);
  for (int i : EvenSubsample(static_cast<int>(points.rows()), options.max_points)) {
    surface.observed.push_back(points.row(i).transpose().cast<double>());
  }
  return surface;
}

}  // namespace


config::OptionsSchema<CeresRefinerOptions> CeresRefinerSchema() {
  using O = CeresRefinerOptions;
  config::OptionsSchema<O> s;
  s.Add("loss", &O::loss)
      .Choices({{"huber", CeresLoss::kHuber}, {"cauchy", CeresLoss::kCauchy}, {"none", CeresLoss::kNone}}).Help("robust loss on every residual: huber, cauchy or none");
  s.Add("scale_m", &O::scale_m).Min(1e-9).Unit("m").Help("robust loss scale: residuals beyond it are down-weighted");
  s.Add("use_covariance", &O::use_covariance)
      .Help("whiten keypoint residuals by the voter's covariances when it wrote them");
  s.Add("covariance_floor_m", &O::covariance_floor_m)
      .Min(0)
      .Unit("m")
      .Help("standard deviation added in quadrature to each covariance before whitening");
  s.Add("point_to_plane", &O::point_to_plane)
      .Help("add point-to-plane residuals between the observed points and the posed model surface");
  s.Add("point_to_plane_weight", &O::point_to_plane_weight)
      .Min(1e-9)
      .Help("total weight of the point-to-plane term relative to the keypoint term (independent of max_points)");
  s.Add("max_points", &O::max_points).Min(0).Help("observed points used for point-to-plane, spread evenly (0 = all)");
  s.Add("outer_iterations", &O::outer_iterations)
      .Range(1, 100)
      .Help("point-to-plane correspondence searches, each followed by a Ceres solve");
  s.Add("max_correspondence_m", &O::max_correspondence_m)
      .Min(1e-9)
      .Unit("m")
      .Help("observed points farther than this from their nearest model vertex are not used");
  s.Add("normal_neighbours", &O::normal_neighbours)
      .Range(3, 1000)
      .Help("neighbours for model normals when the model has neither normals nor faces");
  s.Add("max_iterations", &O::max_iterations).Range(1, 10000).Help("Ceres iterations per solve");
  s.Add("num_threads", &O::num_threads).Range(1, 256).Help("Ceres threads (1 keeps results deterministic)");
  return s;
}

util::Result<std::unique_ptr<CeresRefiner>> CeresRefiner::Create(const CeresRefinerOptions& options) {
  PV_RETURN_IF_ERROR(CeresRefinerSchema().Validate(options, "refiner/ceres"));
  return std::unique_ptr<CeresRefiner>(new CeresRefiner(options));
}

CeresRefiner::CeresRefiner(const CeresRefinerOptions& options)
    : options_(options) {}

util::Result<pipeline::RefineResult> CeresRefiner::Refine(const pipeline::RefineInput& input) const {
  PV_RETURN_IF_ERROR(CheckPose(input.cam_from_obj, "initial pose"));
  if ((input.model_points == nullptr) != (input.keypoints == nullptr)) {
    return util::FailedPrecondition("RefineInput::model_points and RefineInput::keypoints must be given together");
  }
  std::vector<KeypointResidual> keypoint_residuals;
  if (input.keypoints != nullptr) {
    auto residuals = KeypointResiduals(*input.model_points, *input.keypoints, options_);
    if (!residuals.ok()) return residuals.status();
    keypoint_residuals = std::move(residuals).value();
  }
  SurfaceData surface;
  if (options_.point_to_plane) {
    auto prepared = PrepareSurface(input, options_);
    if (!prepared.ok()) return prepared.status();
    surface = std::move(prepared).value();
  } else if (input.keypoints == nullptr) {
    return util::FailedPrecondition("nothing to fit: no keypoints and point_to_plane is off");
  } else if (keypoint_residuals.size() < 3) {
    return util::Degenerate("keypoint refinement needs at least 3 usable fields, got " +
                            std::to_string(keypoint_residuals.size()));
  }

  Eigen::Quaterniond rotation(input.cam_from_obj.rotation);
  rotation.normalize();
  Eigen::Vector3d translation = input.cam_from_obj.translation;
  const auto num_keypoints = static_cast<int>(keypoint_residuals.size());
  const double max_squared_distance = options_.max_correspondence_m * options_.max_correspondence_m;

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options_.max_iterations;
  solver_options.num_threads = options_.num_threads;
  solver_options.function_tolerance = kFunctionTolerance;
  solver_options.gradient_tolerance = kGradientTolerance;
  solver_options.parameter_tolerance = kParameterTolerance;
  solver_options.logging_type = ceres::SILENT;

  ceres::Solver::Summary summary;
  pipeline::RefineResult result;
  int num_plane_residuals = 0;
  int outer = 0;
  const int num_outer = options_.point_to_plane ? options_.outer_iterations : 1;
  const std::unique_ptr<ceres::LossFunction> keypoint_loss = MakeLoss(options_.loss, options_.scale_m, 1.0);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  while (outer < num_outer) {
    ++outer;
    std::unique_ptr<ceres::LossFunction> plane_loss;  // declared before the problem, so it outlives it
    ceres::Problem problem(problem_options);
    problem.AddParameterBlock(rotation.coeffs().data(), 4, new ceres::EigenQuaternionManifold);
    problem.AddParameterBlock(translation.data(), 3);
    for (const KeypointResidual& r : keypoint_residuals) {
      problem.AddResidualBlock(new KeypointCost(r.model, r.observed, r.sqrt_information), keypoint_loss.get(),
                               rotation.coeffs().data(), translation.data());
    }
    if (options_.point_to_plane) {
      const Eigen::Matrix3d object_from_cam = rotation.toRotationMatrix().transpose();
      struct Pair {
        Eigen::Vector3d observed, vertex, normal;
      };
      std::vector<Pair> pairs;
      pairs.reserve(surface.observed.size());
      for (const Eigen::Vector3d& p : surface.observed) {
        const Eigen::Vector3f query = (object_from_cam * (p - translation)).cast<float>();
        float squared_distance = 0;
        const int k = surface.vertices->Nearest(query, &squared_distance);
        if (k < 0 || squared_distance > max_squared_distance) continue;
        const Eigen::Vector3d normal = surface.normals.row(k).transpose().cast<double>();
        if (normal.squaredNorm() == 0) continue;
        pairs.push_back({p, surface.vertices->points().row(k).transpose().cast<double>(), normal});
      }
      num_plane_residuals = static_cast<int>(pairs.size());
      if (3 * num_keypoints + num_plane_residuals < 6) {
        return util::Degenerate("too few residuals for 6 unknowns: " + std::to_string(num_keypoints) +
                                " keypoints and " + std::to_string(num_plane_residuals) +
                                " point-to-plane pairs within " + std::to_string(options_.max_correspondence_m) + " m");
      }
      if (!pairs.empty()) {
        const double weight =
            options_.point_to_plane_weight * std::max(num_keypoints, 1) / static_cast<double>(pairs.size());
        plane_loss = MakeLoss(options_.loss, options_.scale_m, weight);
        for (const Pair& pair : pairs) {
          problem.AddResidualBlock(new PointToPlaneCost(pair.observed, pair.vertex, pair.normal), plane_loss.get(),
                                   rotation.coeffs().data(), translation.data());
        }
      }
    }
    const Eigen::Quaterniond rotation_before = rotation;
    const Eigen::Vector3d translation_before = translation;
    ceres::Solve(solver_options, &problem, &summary);
    result.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    if (!summary.IsSolutionUsable() || !rotation.coeffs().allFinite() || !translation.allFinite()) {
      return util::Internal("Ceres found no usable solution: " + summary.BriefReport());
    }
    rotation.normalize();
    const double step = std::max(rotation.angularDistance(rotation_before), (translation - translation_before).norm());
    if (step < kOuterStepTolerance) break;
  }

  result.cam_from_obj.rotation = rotation.toRotationMatrix();
  result.cam_from_obj.translation = translation;
  result.report = std::to_string(num_keypoints) + " keypoint + " + std::to_string(num_plane_residuals) +
                  " point-to-plane residuals, " + std::to_string(outer) + " outer iteration(s); " +
                  summary.BriefReport();
  return result;
}

std::vector<std::string> CeresRefiner::Requires() const { return {std::string(plugin::capability::kPose)}; }
std::vector<std::string> CeresRefiner::Provides() const { return {std::string(plugin::capability::kPose)}; }

}  // namespace posevote::solvers
