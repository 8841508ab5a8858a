#include "solvers/icp_refiner.h"

#include <pcl/console/print.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/correspondence_estimation.h>
#include <pcl/registration/icp.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "posevote/geometry/kdtree.h"
#include "solvers/common.h"
#include "solvers/normals.h"

namespace posevote::solvers {

namespace {

// The method's words: the schema's choices, and the word in messages.
const std::vector<std::pair<std::string, IcpMethod>>& MethodChoices() {
  static const std::vector<std::pair<std::string, IcpMethod>> kChoices = {{"point_to_point", IcpMethod::kPointToPoint},
                                                                          {"point_to_plane", IcpMethod::kPointToPlane}};
  return kChoices;
}

const std::string& MethodName(IcpMethod method) {
  const auto& choices = MethodChoices();
  return std::find_if(choices.begin(), choices.end(), [&](const auto& c) { return c.second == method; })->first;
}

// PCL's correspondence step (every source point to its nearest target point within the
// distance threshold; reciprocal pairs on request) on geometry::KdTree (nanoflann) instead of
// PCL's FLANN tree: Debian's FLANN opens an OpenMP parallel region for every single-point
// query (~1.2 µs each on the build machine), which made a 2000-point ICP iteration ~10 ms.
// Distances are squared (m²), as PCL's own estimator writes them.
template <typename Point>
class NanoflannCorrespondences final : public pcl::registration::CorrespondenceEstimationBase<Point, Point, float> {
 public:
  using Base = pcl::registration::CorrespondenceEstimationBase<Point, Point, float>;
  explicit NanoflannCorrespondences(std::shared_ptr<const geometry::KdTree<float>> target)
      : target_index_(std::move(target)) {
    this->corr_name_ = "NanoflannCorrespondences";
  }

  void determineCorrespondences(pcl::Correspondences& correspondences, double max_distance) override {
    correspondences.clear();
    if (!this->input_) return;
    const double max_squared = max_distance * max_distance;
    correspondences.reserve(this->input_->size());
    for (std::size_t i = 0; i < this->input_->size(); ++i) {
      float squared_distance = 0;
      const int match = target_index_->Nearest((*this->input_)[i].getVector3fMap(), &squared_distance);
      if (match < 0 || squared_distance > max_squared) continue;
      correspondences.emplace_back(static_cast<int>(i), match, squared_distance);
    }
  }

  void determineReciprocalCorrespondences(pcl::Correspondences& correspondences, double max_distance) override {
    determineCorrespondences(correspondences, max_distance);
    if (correspondences.empty()) return;
    Points3f source(static_cast<Eigen::Index>(this->input_->size()), 3);
    for (std::size_t i = 0; i < this->input_->size(); ++i) {
      source.row(static_cast<Eigen::Index>(i)) = (*this->input_)[i].getVector3fMap().transpose();
    }
    const geometry::KdTree<float> source_index(std::move(source));
    pcl::Correspondences reciprocal;
    for (const pcl::Correspondence& c : correspondences) {
      const Eigen::Vector3f target = target_index_->points().row(c.index_match).transpose();
      if (source_index.Nearest(target, nullptr) == c.index_query) reciprocal.push_back(c);
    }
    correspondences.swap(reciprocal);
  }

  typename Base::Ptr clone() const override { return std::make_shared<NanoflannCorrespondences>(*this); }

 private:
  std::shared_ptr<const geometry::KdTree<float>> target_index_;
};

// Mean squared distance (m²) from each point of `source` to its nearest target point, over
// the pairs within `max_distance` (PCL's getFitnessScore, on the nanoflann index).
template <typename Point>
double FitnessScore(const pcl::PointCloud<Point>& source, const Eigen::Matrix4f& transform,
                    const geometry::KdTree<float>& target, double max_distance) {
  double sum = 0;
  int count = 0;
  for (const Point& p : source) {
    const Eigen::Vector3f x = transform.topLeftCorner<3, 3>() * p.getVector3fMap() + transform.topRightCorner<3, 1>();
    float squared_distance = 0;
    if (target.Nearest(x, &squared_distance) >= 0 && squared_distance <= max_distance * max_distance) {
      sum += squared_distance;
      ++count;
    }
  }
  return count > 0 ? sum / count : std::numeric_limits<double>::max();
}

// Exposes the iteration count that PCL keeps protected.
template <typename Icp>
class CountingIcp : public Icp {
 public:
  int iterations() const { return this->nr_iterations_; }
};

std::string ConvergenceStateName(int state) {
  using Criteria = pcl::registration::DefaultConvergenceCriteria<float>;
  switch (state) {
    case Criteria::CONVERGENCE_CRITERIA_NOT_CONVERGED:
      return "not converged";
    case Criteria::CONVERGENCE_CRITERIA_ITERATIONS:
      return "max iterations";
    case Criteria::CONVERGENCE_CRITERIA_TRANSFORM:
      return "transformation epsilon";
    case Criteria::CONVERGENCE_CRITERIA_ABS_MSE:
      return "absolute MSE";
    case Criteria::CONVERGENCE_CRITERIA_REL_MSE:
      return "relative MSE";
    case Criteria::CONVERGENCE_CRITERIA_NO_CORRESPONDENCES:
      return "too few correspondences";
    case Criteria::CONVERGENCE_CRITERIA_FAILURE_AFTER_MAX_ITERATIONS:
      return "failure after max iterations";
  }
  return "unknown";
}

template <typename Point>
void SetXyz(Point& p, const Eigen::Vector3f& x) {
  p.x = x.x();
  p.y = x.y();
  p.z = x.z();
}

// Runs `icp` (configured by `options`) from `source` onto `target` and composes the
// correction with `initial`.
template <typename Icp, typename Point>
util::Result<pipeline::RefineResult> Align(Icp& icp, const std::shared_ptr<pcl::PointCloud<Point>>& source,
                                           const std::shared_ptr<pcl::PointCloud<Point>>& target,
                                           const IcpRefinerOptions& options, const geometry::Rigid3d& initial) {
  Points3f target_points(static_cast<Eigen::Index>(target->size()), 3);
  for (std::size_t j = 0; j < target->size(); ++j) {
    target_points.row(static_cast<Eigen::Index>(j)) = (*target)[j].getVector3fMap().transpose();
  }
  const auto target_index = std::make_shared<const geometry::KdTree<float>>(std::move(target_points));
  icp.setCorrespondenceEstimation(std::make_shared<NanoflannCorrespondences<Point>>(target_index));
  // PCL's own target tree would only serve its FLANN correspondence step: never build it.
  icp.setSearchMethodTarget(std::make_shared<pcl::search::KdTree<Point>>(), /*force_no_recompute=*/true);
  icp.setInputSource(source);
  icp.setInputTarget(target);
  icp.setMaximumIterations(options.max_iterations);
  icp.setMaxCorrespondenceDistance(options.max_correspondence_m);
  icp.setTransformationEpsilon(options.transformation_epsilon);
  pcl::PointCloud<Point> aligned;
  icp.align(aligned);
  const int state = static_cast<int>(icp.getConvergeCriteria()->getConvergenceState());
  if (!icp.hasConverged()) {
    return util::Degenerate("ICP (" + MethodName(options.method) + ") stopped: " + ConvergenceStateName(state) + " within " +
                            std::to_string(options.max_correspondence_m) + " m after " +
                            std::to_string(icp.iterations()) + " iterations");
  }
  const Eigen::Matrix4d correction = icp.getFinalTransformation().template cast<double>();
  if (!correction.allFinite()) return util::Internal("ICP (" + MethodName(options.method) + ") produced a non-finite transform");
  // Re-project onto SO(3): the float product of many steps drifts from orthonormality.
  const Eigen::Quaterniond rotation(Eigen::Matrix3d(correction.topLeftCorner<3, 3>()));
  geometry::Rigid3d delta{rotation.normalized().toRotationMatrix(), correction.topRightCorner<3, 1>()};
  pipeline::RefineResult result;
  result.cam_from_obj = delta * initial;
  result.iterations = icp.iterations();
  result.report =
      "icp " + MethodName(options.method) + ": " + ConvergenceStateName(state) + " after " + std::to_string(result.iterations) +
      " iterations, " + std::to_string(source->size()) + " source / " + std::to_string(target->size()) +
      " target points, fitness " +
      std::to_string(FitnessScore(*source, icp.getFinalTransformation(), *target_index, options.max_correspondence_m)) +
      " m^2";
  return result;
}

}  // namespace


config::OptionsSchema<IcpRefinerOptions> IcpRefinerSchema() {
  using O = IcpRefinerOptions;
  config::OptionsSchema<O> s;
  s.Add("method", &O::method)
      .Choices(MethodChoices())
      .Help("ICP objective: point_to_point (SVD step) or point_to_plane (target normals)");
  s.Add("max_iterations", &O::max_iterations).Range(1, 100000).Help("ICP iterations at most (PVN3D used 500)");
  s.Add("max_correspondence_m", &O::max_correspondence_m)
      .Min(1e-9)
      .Unit("m")
      .Help("source-target pairs farther apart than this are rejected");
  s.Add("transformation_epsilon", &O::transformation_epsilon)
      .Min(0)
      .Unit("m^2")
      .Help("converged when one step's squared translation is below this (and its rotation as small)");
  s.Add("max_points", &O::max_points).Min(0).Help("points per cloud, spread evenly (0 = all)");
  s.Add("normal_neighbours", &O::normal_neighbours)
      .Range(3, 1000)
      .Help("neighbours for the observed points' normals (point_to_plane)");
  return s;
}

util::Result<std::unique_ptr<IcpRefiner>> IcpRefiner::Create(const IcpRefinerOptions& options) {
  PV_RETURN_IF_ERROR(IcpRefinerSchema().Validate(options, "refiner/icp"));
  return std::unique_ptr<IcpRefiner>(new IcpRefiner(options));
}

IcpRefiner::IcpRefiner(const IcpRefinerOptions& options)
    : options_(options), point_to_plane_(options.method == IcpMethod::kPointToPlane) {
  // PCL prints "Not enough correspondences found" to stderr for every ICP that cannot pair its
  // points. Refine reports that as a Status (the pipeline names the stage and the object), so
  // PCL's console is silenced (L_ALWAYS) when the first ICP refiner is made; the level is a
  // process-wide PCL setting.
  static std::once_flag quiet;
  std::call_once(quiet, [] { pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS); });
}

util::Result<pipeline::RefineResult> IcpRefiner::Refine(const pipeline::RefineInput& input) const {
  PV_RETURN_IF_ERROR(CheckPose(input.cam_from_obj, "initial pose"));
  if (input.votes == nullptr) return util::FailedPrecondition("ICP needs RefineInput::votes (observed points)");
  if (input.model == nullptr) return util::FailedPrecondition("ICP needs RefineInput::model (model vertices)");
  const Eigen::Map<const Points3f> observed = input.votes->PointsMatrix();
  const Points3f& vertices = input.model->vertices;
  if (!observed.allFinite()) return util::InvalidArgument("observed object points are not all finite");
  if (!vertices.allFinite()) return util::InvalidArgument("model vertices are not all finite");

  const std::vector<int> source_rows = EvenSubsample(static_cast<int>(vertices.rows()), options_.max_points);
  const std::vector<int> target_rows = EvenSubsample(static_cast<int>(observed.rows()), options_.max_points);
  const Eigen::Matrix3f rotation = input.cam_from_obj.rotation.cast<float>();
  const Eigen::Vector3f translation = input.cam_from_obj.translation.cast<float>();

  if (!point_to_plane_) {
    auto source = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    auto target = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    for (int i : source_rows) SetXyz(source->emplace_back(), rotation * vertices.row(i).transpose() + translation);
    for (int i : target_rows) SetXyz(target->emplace_back(), observed.row(i).transpose());
    if (source->size() < 3 || target->size() < 3) {
      return util::Degenerate("ICP needs at least 3 model and 3 observed points, got " +
                              std::to_string(source->size()) + " and " + std::to_string(target->size()));
    }
    CountingIcp<pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ>> icp;
    return Align(icp, source, target, options_, input.cam_from_obj);
  }

  Points3f target_points(static_cast<Eigen::Index>(target_rows.size()), 3);
  for (std::size_t j = 0; j < target_rows.size(); ++j)
    target_points.row(static_cast<Eigen::Index>(j)) = observed.row(target_rows[j]);
  const Points3f target_normals = EstimateNormals(target_points, options_.normal_neighbours);
  auto source = std::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  auto target = std::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  for (int i : source_rows) {
    pcl::PointNormal& p = source->emplace_back();
    SetXyz(p, rotation * vertices.row(i).transpose() + translation);
    p.normal_x = p.normal_y = p.normal_z = 0;  // unused: the objective uses the target's normals
  }
  for (Eigen::Index j = 0; j < target_points.rows(); ++j) {
    if (target_normals.row(j).squaredNorm() == 0) continue;
    pcl::PointNormal& p = target->emplace_back();
    SetXyz(p, target_points.row(j).transpose());
    p.normal_x = target_normals(j, 0);
    p.normal_y = target_normals(j, 1);
    p.normal_z = target_normals(j, 2);
  }
  if (source->size() < 3 || target->size() < 3) {
    return util::Degenerate(
        "point-to-plane ICP needs at least 3 model points and 3 observed points with normals, got " +
        std::to_string(source->size()) + " and " + std::to_string(target->size()));
  }
  CountingIcp<pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal>> icp;
  return Align(icp, source, target, options_, input.cam_from_obj);
}

std::vector<std::string> IcpRefiner::Requires() const { return {std::string(plugin::capability::kPose)}; }
std::vector<std::string> IcpRefiner::Provides() const { return {std::string(plugin::capability::kPose)}; }

}  // namespace posevote::solvers
