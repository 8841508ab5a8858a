#include "predictors/oracle.h"

#include <cmath>
#include <functional>
#include <map>
#include <numbers>
#include <random>

#include <Eigen/Geometry>

namespace posevote::predictors {

namespace {
// A unit vector perpendicular to `v` (‖v‖ = 1), uniformly distributed around it.
Eigen::Vector3d RandomPerpendicular(const Eigen::Vector3d& v, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (;;) {
    Eigen::Vector3d r(normal(rng), normal(rng), normal(rng));
    r -= r.dot(v) * v;
    const double n = r.norm();
    if (n > 1e-9) return r / n;
  }
}
Eigen::Vector3d RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (;;) {
    Eigen::Vector3d r(normal(rng), normal(rng), normal(rng));
    const double n = r.norm();
    if (n > 1e-9) return r / n;
  }
}
}  // namespace

util::Result<std::unique_ptr<OraclePredictor>> OraclePredictor::Create(const Options& options) {
  PV_RETURN_IF_ERROR(Schema().Validate(options, "predictor/oracle"));
  return std::unique_ptr<OraclePredictor>(new OraclePredictor(options));
}

config::OptionsSchema<OraclePredictor::Options> OraclePredictor::Schema() {
  config::OptionsSchema<Options> s;
  s.Add("angular_noise_deg", &Options::angular_noise_deg)
      .Range(0, 180)
      .Unit("deg")
      .Help("standard deviation of the rotation of each offset direction");
  s.Add("magnitude_noise", &Options::magnitude_noise).Range(0, 10).Help("relative standard deviation of offset length");
  s.Add("outlier_fraction", &Options::outlier_fraction).Range(0, 1).Help("fraction of offsets replaced by random ones");
  s.Add("confidence", &Options::confidence)
      .Choices({{"error", Confidence::kError}, {"uniform", Confidence::kUniform}})
      .Help("error: confidence falls with the angular error; uniform: all 1");
  s.Add("confidence_scale_deg", &Options::confidence_scale_deg)
      .Range(1e-3, 180)
      .Unit("deg")
      .Help("angular error at which confidence is exp(-1/2)");
  s.Add("center", &Options::center).Help("also predict the object-center field");
  s.Add("directions_only", &Options::directions_only).Help("unit offsets only (no magnitude)");
  s.Add("seed", &Options::seed).Min(0).Help("noise seed (combined with the frame id)");
  return s;
}

std::vector<std::string> OraclePredictor::Provides() const {
  std::vector<std::string> p = {std::string(plugin::capability::kLabels), std::string(plugin::capability::kOffsets),
                                std::string(plugin::capability::kConfidence)};
  if (options_.center) p.emplace_back(plugin::capability::kCenter);
  if (!options_.directions_only) p.emplace_back(plugin::capability::kOffsetMagnitude);
  return p;
}

util::Result<pipeline::FieldPrediction> OraclePredictor::Predict(const pipeline::Frame& frame,
                                                                 const pipeline::Observation& observation,
                                                                 const pipeline::ObjectSet& objects) const {
  const int n = static_cast<int>(observation.points.rows());
  if (static_cast<int>(observation.gt_labels.size()) != n) {
    return util::FailedPrecondition("predictor/oracle needs ground-truth labels: frame '" + frame.frame_id +
                                    "' has no label map (or it does not match the depth image)");
  }
  // All objects must share one keypoint count (the head's K).
  int num_keypoints = -1;
  std::map<int, Points3d> fields_in_cam;  // obj_id → F × 3 camera-frame field points
  // With an instance map, each point's fields are those of the instance it shows (several
  // instances of one object); without one, of the object's (last) ground-truth entry.
  const bool by_instance = static_cast<int>(observation.gt_instances.size()) == n;
  std::vector<Points3d> instance_fields(frame.ground_truth.size());
  for (std::size_t g = 0; g < frame.ground_truth.size(); ++g) {
    const pipeline::ObjectGroundTruth& gt = frame.ground_truth[g];
    auto model = objects.find(gt.obj_id);
    if (model == objects.end()) continue;
    const int k = static_cast<int>(model->second.keypoints.rows());
    if (num_keypoints >= 0 && k != num_keypoints) {
      return util::InvalidArgument("predictor/oracle: objects have different keypoint counts (" +
                                   std::to_string(num_keypoints) + " and " + std::to_string(k) + ")");
    }
    num_keypoints = k;
    fields_in_cam[gt.obj_id] = gt.cam_from_obj.Apply(model->second.FieldPoints(options_.center));
    instance_fields[g] = fields_in_cam[gt.obj_id];
  }
  if (num_keypoints < 0) {
    num_keypoints = objects.empty() ? 0 : static_cast<int>(objects.begin()->second.keypoints.rows());
  }

  pipeline::FieldPrediction out;
  out.num_keypoints = num_keypoints;
  out.has_center = options_.center;
  out.offsets_have_magnitude = !options_.directions_only;
  out.labels.assign(n, 0);
  out.label_scores.assign(n, 1.0f);
  const int num_fields = out.num_fields();
  out.offsets.assign(num_fields, Points3f::Zero(n, 3));
  out.confidences.assign(num_fields, Eigen::VectorXf::Zero(n));

  std::seed_seq seq{static_cast<std::uint64_t>(options_.seed), std::hash<std::string>{}(frame.frame_id)};
  std::mt19937_64 rng(seq);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double angular_sigma = options_.angular_noise_deg * std::numbers::pi / 180.0;
  const bool error_confidence = options_.confidence == Confidence::kError;

  for (int i = 0; i < n; ++i) {
    const Points3d* fields = nullptr;
    if (by_instance) {
      const int g = observation.gt_instances[i] - 1;
      if (g >= 0 && g < static_cast<int>(instance_fields.size()) && instance_fields[static_cast<std::size_t>(g)].rows() > 0 &&
          frame.ground_truth[static_cast<std::size_t>(g)].obj_id == observation.gt_labels[i]) {
        fields = &instance_fields[static_cast<std::size_t>(g)];
      }
    } else if (auto found = fields_in_cam.find(observation.gt_labels[i]); found != fields_in_cam.end()) {
      fields = &found->second;
    }
    if (fields == nullptr) continue;
    out.labels[i] = observation.gt_labels[i];
    const Eigen::Vector3d p = observation.points.row(i).cast<double>().transpose();
    for (int f = 0; f < num_fields; ++f) {
      const Eigen::Vector3d truth = p - fields->row(f).transpose();
      const double length = truth.norm();
      const Eigen::Vector3d true_dir = length > 0 ? Eigen::Vector3d(truth / length) : Eigen::Vector3d::UnitZ();
      Eigen::Vector3d dir = true_dir;
      double noisy_length = length;
      if (options_.outlier_fraction > 0 && uniform(rng) < options_.outlier_fraction) {
        dir = RandomUnit(rng);
        noisy_length = 2.0 * length * uniform(rng);
      } else {
        if (angular_sigma > 0) {
          dir = Eigen::AngleAxisd(angular_sigma * normal(rng), RandomPerpendicular(true_dir, rng)) * true_dir;
        }
        if (options_.magnitude_noise > 0) noisy_length = length * std::max(0.0, 1.0 + options_.magnitude_noise * normal(rng));
      }
      const Eigen::Vector3d offset = options_.directions_only ? dir : Eigen::Vector3d(dir * noisy_length);
      out.offsets[f].row(i) = offset.cast<float>().transpose();
      double c = 1.0;
      if (error_confidence) {
        const double error_deg = std::acos(std::clamp(dir.dot(true_dir), -1.0, 1.0)) * 180.0 / std::numbers::pi;
        c = std::max(1e-3, std::exp(-0.5 * std::pow(error_deg / options_.confidence_scale_deg, 2)));
      }
      out.confidences[f][i] = static_cast<float>(c);
    }
  }
  return out;
}

}  // namespace posevote::predictors
