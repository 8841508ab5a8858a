#include "posevote/eval/bop_errors.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "common.h"
#include "posevote/io/bop_writer.h"
#include "posevote/render/rasterizer.h"
#include "posevote/util/check.h"

namespace posevote::eval {
namespace {

using internal::kInf;

Eigen::Vector3d Point(const Points3f& points, Eigen::Index i) { return points.row(i).cast<double>().transpose(); }

void CheckInputs(const Points3f& model_points, std::span<const geometry::Rigid3d> symmetries) {
  PV_CHECK_MSG(model_points.rows() > 0, "BOP pose errors need at least one model point");
  PV_CHECK_MSG(!symmetries.empty(), "BOP pose errors need at least one symmetry transform (the identity)");
}

// bop_toolkit's depth → distance conversion of one pixel: x = (u − cx)/fx, y = (v − cy)/fy.
double RayDistance(double x, double y, float depth) {
  const double d = depth;
  return std::sqrt((x * d) * (x * d) + (y * d) * (y * d) + d * d);
}

Eigen::Vector2d Project(const geometry::CameraIntrinsics& k, const Eigen::Vector3d& x) {
  return {k.fx * x.x() / x.z() + k.cx, k.fy * x.y() / x.z() + k.cy};
}

// min over symmetries of max over points of dist(estimate_i, truth·sym·p_i), where `distance_sq`
// maps (estimate-side value i, truth-posed point) to a squared distance. A symmetry's maximum
// is abandoned once it exceeds the best so far: it cannot become the minimum.
template <typename DistanceSq>
double MinOverSymmetriesOfMax(const Points3f& model_points, const geometry::Rigid3d& truth,
                              std::span<const geometry::Rigid3d> symmetries, const DistanceSq& distance_sq) {
  double best_sq = kInf;
  for (const geometry::Rigid3d& sym : symmetries) {
    const geometry::Rigid3d truth_sym = truth * sym;
    double max_sq = 0;
    for (Eigen::Index i = 0; i < model_points.rows() && max_sq <= best_sq; ++i) {
      max_sq = std::max(max_sq, distance_sq(i, truth_sym * Point(model_points, i)));
    }
    best_sq = std::min(best_sq, max_sq);
  }
  return std::sqrt(best_sq);
}

// The plain min over symmetries of max over points of distance(sym, p): no early exit.
template <typename Distance>
double BruteForceMinOfMax(const Points3f& model_points, std::span<const geometry::Rigid3d> symmetries,
                          const Distance& distance) {
  CheckInputs(model_points, symmetries);
  double best = kInf;
  for (const geometry::Rigid3d& sym : symmetries) {
    double worst = 0;
    for (Eigen::Index i = 0; i < model_points.rows(); ++i)
      worst = std::max(worst, distance(sym, Point(model_points, i)));
    best = std::min(best, worst);
  }
  return best;
}

}  // namespace

std::vector<geometry::Rigid3d> SymmetryTransformations(const io::BopModelInfo& info, double max_sym_disc_step) {
  PV_CHECK_MSG(max_sym_disc_step > 0, "max_sym_disc_step must be positive");
  std::vector<geometry::Rigid3d> discrete = {geometry::Rigid3d()};
  discrete.insert(discrete.end(), info.symmetries_discrete.begin(), info.symmetries_discrete.end());
  std::vector<geometry::Rigid3d> continuous;
  for (const io::BopContinuousSymmetry& sym : info.symmetries_continuous) {
    const int steps = static_cast<int>(std::ceil(std::numbers::pi / max_sym_disc_step));
    const double step = 2.0 * std::numbers::pi / steps;
    const Eigen::Vector3d axis = sym.axis.normalized();
    for (int k = 0; k < steps; ++k) {
      geometry::Rigid3d r;
      r.rotation = Eigen::AngleAxisd(k * step, axis).toRotationMatrix();
      r.translation = -r.rotation * sym.offset_m + sym.offset_m;
      continuous.push_back(r);
    }
  }
  if (continuous.empty()) return discrete;
  std::vector<geometry::Rigid3d> out;
  out.reserve(discrete.size() * continuous.size());
  for (const geometry::Rigid3d& d : discrete) {
    for (const geometry::Rigid3d& c : continuous) out.push_back(c * d);
  }
  return out;
}

NearestFields NearestSymmetricFields(const Points3d& voted, const geometry::Rigid3d& truth, const Points3d& fields,
                                     std::span<const geometry::Rigid3d> symmetries) {
  const auto at = [&](const geometry::Rigid3d& pose) {
    NearestFields n;
    n.fields = pose.Apply(fields);
    n.mean_error = (voted - n.fields).rowwise().norm().mean();
    return n;
  };
  if (symmetries.empty()) return at(truth);
  NearestFields best = at(truth * symmetries.front());
  for (const geometry::Rigid3d& sym : symmetries.subspan(1)) {
    NearestFields candidate = at(truth * sym);
    if (candidate.mean_error < best.mean_error) best = std::move(candidate);
  }
  return best;
}

double MssdError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 std::span<const geometry::Rigid3d> symmetries) {
  CheckInputs(model_points, symmetries);
  const Points3d posed = estimate.Apply(model_points.cast<double>());
  return MinOverSymmetriesOfMax(model_points, truth, symmetries, [&](Eigen::Index i, const Eigen::Vector3d& x) {
    return (posed.row(i).transpose() - x).squaredNorm();
  });
}

double MspdError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 std::span<const geometry::Rigid3d> symmetries, const geometry::CameraIntrinsics& camera) {
  CheckInputs(model_points, symmetries);
  Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> projected(model_points.rows(), 2);
  for (Eigen::Index i = 0; i < model_points.rows(); ++i) {
    projected.row(i) = Project(camera, estimate * Point(model_points, i)).transpose();
  }
  return MinOverSymmetriesOfMax(model_points, truth, symmetries, [&](Eigen::Index i, const Eigen::Vector3d& x) {
    return (projected.row(i).transpose() - Project(camera, x)).squaredNorm();
  });
}

double ProjError(const Points3f& model_points, const geometry::Rigid3d& estimate, const geometry::Rigid3d& truth,
                 const geometry::CameraIntrinsics& camera) {
  PV_CHECK_MSG(model_points.rows() > 0, "ProjError needs model points");
  double sum = 0;
  for (Eigen::Index i = 0; i < model_points.rows(); ++i) {
    const Eigen::Vector3d p = Point(model_points, i);
    sum += (Project(camera, estimate * p) - Project(camera, truth * p)).norm();
  }
  return sum / static_cast<double>(model_points.rows());
}

double MssdErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth, std::span<const geometry::Rigid3d> symmetries) {
  return BruteForceMinOfMax(model_points, symmetries, [&](const geometry::Rigid3d& sym, const Eigen::Vector3d& p) {
    return (estimate * p - truth * (sym * p)).norm();
  });
}

double MspdErrorBruteForce(const Points3f& model_points, const geometry::Rigid3d& estimate,
                           const geometry::Rigid3d& truth, std::span<const geometry::Rigid3d> symmetries,
                           const geometry::CameraIntrinsics& camera) {
  return BruteForceMinOfMax(model_points, symmetries, [&](const geometry::Rigid3d& sym, const Eigen::Vector3d& p) {
    return (Project(camera, estimate * p) - Project(camera, truth * (sym * p))).norm();
  });
}

cv::Mat DepthToDistance(const cv::Mat& depth, const geometry::CameraIntrinsics& camera) {
  PV_CHECK_MSG(depth.type() == CV_32FC1, "DepthToDistance needs a CV_32FC1 depth image");
  cv::Mat distance(depth.rows, depth.cols, CV_64FC1);
  for (int v = 0; v < depth.rows; ++v) {
    const double y = (v - camera.cy) / camera.fy;
    const float* in = depth.ptr<float>(v);
    double* out = distance.ptr<double>(v);
    for (int u = 0; u < depth.cols; ++u) {
      out[u] = RayDistance((u - camera.cx) / camera.fx, y, in[u]);
    }
  }
  return distance;
}

std::vector<double> VsdFromDepth(const cv::Mat& depth_test, const cv::Mat& depth_estimate, const cv::Mat& depth_truth,
                                 const geometry::CameraIntrinsics& camera, double diameter_m,
                                 const VsdOptions& options) {
  PV_CHECK_MSG(depth_test.type() == CV_32FC1 && depth_estimate.type() == CV_32FC1 && depth_truth.type() == CV_32FC1,
               "VSD needs CV_32FC1 depth images");
  PV_CHECK_MSG(depth_test.size() == depth_estimate.size() && depth_test.size() == depth_truth.size(),
               "VSD needs three depth images of the same size");
  // The "bop19" visibility masks, as the BOP writer computes scene_gt_info's visible masks.
  const cv::Mat visib_gt = io::EstimateVisibleMaskBop19(depth_test, depth_truth, camera, options.delta_m);
  const cv::Mat visib_est_own = io::EstimateVisibleMaskBop19(depth_test, depth_estimate, camera, options.delta_m);
  const double scale = options.normalized_by_diameter ? 1.0 / diameter_m : 1.0;
  std::int64_t union_count = 0, inter_count = 0;
  std::vector<std::int64_t> cost_counts(options.taus.size(), 0);
  for (int v = 0; v < depth_test.rows; ++v) {
    const double y = (v - camera.cy) / camera.fy;
    const float* est_row = depth_estimate.ptr<float>(v);
    const float* gt_row = depth_truth.ptr<float>(v);
    const std::uint8_t* gt_visible = visib_gt.ptr<std::uint8_t>(v);
    const std::uint8_t* est_visible = visib_est_own.ptr<std::uint8_t>(v);
    for (int u = 0; u < depth_test.cols; ++u) {
      const bool in_gt = gt_visible[u] != 0;
      const bool in_est = est_visible[u] != 0 || (in_gt && est_row[u] > 0);
      if (!in_gt && !in_est) continue;
      ++union_count;
      if (!(in_gt && in_est)) continue;
      ++inter_count;
      const double x = (u - camera.cx) / camera.fx;
      const double d = std::abs(RayDistance(x, y, gt_row[u]) - RayDistance(x, y, est_row[u])) * scale;
      for (std::size_t t = 0; t < options.taus.size(); ++t) {
        if (d >= options.taus[t]) ++cost_counts[t];
      }
    }
  }
  std::vector<double> errors(options.taus.size(), 1.0);
  if (union_count == 0) return errors;
  for (std::size_t t = 0; t < options.taus.size(); ++t) {
    errors[t] = static_cast<double>(cost_counts[t] + union_count - inter_count) / static_cast<double>(union_count);
  }
  return errors;
}

util::Result<std::vector<double>> VsdError(const geometry::TriangleMesh& mesh, const geometry::Rigid3d& estimate,
                                           const geometry::Rigid3d& truth, const cv::Mat& depth_test,
                                           const geometry::CameraIntrinsics& camera, double diameter_m,
                                           const VsdOptions& options) {
  if (depth_test.type() != CV_32FC1 || depth_test.cols != camera.width || depth_test.rows != camera.height) {
    return util::InvalidArgument("VSD: the test depth must be CV_32FC1 of the camera's size " +
                                 std::to_string(camera.width) + "x" + std::to_string(camera.height));
  }
  auto depth_estimate = render::RenderDepth(mesh, estimate, camera);
  if (!depth_estimate.ok()) return depth_estimate.status();
  auto depth_truth = render::RenderDepth(mesh, truth, camera);
  if (!depth_truth.ok()) return depth_truth.status();
  return VsdFromDepth(depth_test, depth_estimate.value(), depth_truth.value(), camera, diameter_m, options);
}

bool SpheresOverlap(const Eigen::Vector3d& t_estimate, const Eigen::Vector3d& t_truth, double diameter_m) {
  return (t_estimate - t_truth).norm() < diameter_m;
}

bool SphereProjectionsOverlap(const Eigen::Vector3d& t_estimate, const Eigen::Vector3d& t_truth, double radius_m) {
  if (t_estimate.z() == 0 || t_truth.z() == 0) return false;
  const Eigen::Vector2d a = t_estimate.head<2>() / t_estimate.z();
  const Eigen::Vector2d b = t_truth.head<2>() / t_truth.z();
  return (a - b).norm() < radius_m * (1.0 / t_estimate.z() + 1.0 / t_truth.z());
}

double BopMspdScale(int image_width) {
  PV_CHECK_MSG(image_width > 0, "image width must be positive");
  return 640.0 / static_cast<double>(image_width);
}

}  // namespace posevote::eval
