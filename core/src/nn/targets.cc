// Training targets and augmentation (torch-free TU).
#include "posevote/nn/targets.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <string>

#include <opencv2/imgproc.hpp>

namespace posevote::nn {

int PointTargets::num_foreground() const {
  return static_cast<int>(std::count_if(labels.begin(), labels.end(), [](int l) { return l > 0; }));
}

geometry::Rigid3d CanonicalSymmetricPose(const geometry::Rigid3d& pose, const std::vector<geometry::Rigid3d>& symmetries) {
  geometry::Rigid3d best = pose;
  double best_trace = -std::numeric_limits<double>::infinity();
  for (const geometry::Rigid3d& s : symmetries) {
    const geometry::Rigid3d candidate = pose * s;
    const double trace = candidate.rotation.trace();
    if (trace > best_trace + 1e-12) best = candidate, best_trace = trace;
  }
  return best;
}

util::Result<PointTargets> ComputePointTargets(const pipeline::Frame& frame, const pipeline::Observation& observation,
                                               const pipeline::ObjectSet& objects, int num_keypoints,
                                               bool canonical_symmetries) {
  const int n = static_cast<int>(observation.points.rows());
  if (static_cast<int>(observation.gt_labels.size()) != n) {
    return util::FailedPrecondition("frame " + frame.frame_id +
                                    ": no ground-truth labels per point (the frame has no visible-mask label map)");
  }
  if (num_keypoints < 0) return util::InvalidArgument("num_keypoints must be >= 0");
  PointTargets t;
  t.num_keypoints = num_keypoints;
  t.labels = observation.gt_labels;
  t.offsets.assign(num_keypoints + 1, Points3f::Zero(n, 3));

  // Posed fields (K keypoints + center) of every ground-truth instance, in ground_truth order,
  // and each object's instances by id.
  std::vector<Points3d> fields;  // (K + 1) × 3 each, camera frame
  std::map<int, std::vector<int>> instances_of;
  for (const pipeline::ObjectGroundTruth& gt : frame.ground_truth) {
    auto it = objects.find(gt.obj_id);
    if (it == objects.end()) {
      return util::InvalidArgument("frame " + frame.frame_id + ": object " + std::to_string(gt.obj_id) +
                                   " has a ground-truth pose but no model");
    }
    const pipeline::ObjectModel& model = it->second;
    if (model.keypoints.rows() != num_keypoints) {
      return util::InvalidArgument("object " + std::to_string(gt.obj_id) + " (" + model.name + ") has " +
                                   std::to_string(model.keypoints.rows()) + " keypoints; the head expects " +
                                   std::to_string(num_keypoints));
    }
    const geometry::Rigid3d pose =
        canonical_symmetries ? CanonicalSymmetricPose(gt.cam_from_obj, model.symmetries) : gt.cam_from_obj;
    instances_of[gt.obj_id].push_back(static_cast<int>(fields.size()));
    fields.push_back(pose.Apply(model.FieldPoints(true)));
  }
  const bool has_instances = static_cast<int>(observation.gt_instances.size()) == n;
  for (int i = 0; i < n; ++i) {
    const int label = t.labels[i];
    if (label <= 0) continue;
    auto it = instances_of.find(label);
    if (it == instances_of.end()) {
      return util::InvalidArgument("frame " + frame.frame_id + ": label " + std::to_string(label) +
                                   " in the masks has no ground-truth pose");
    }
    const Eigen::Vector3d p = observation.points.row(i).cast<double>().transpose();
    // The point's own instance from the instance mask (1 + its index in ground_truth) when it
    // names an instance of the labelled object; else the instance whose center is nearest.
    int best = it->second.front();
    const int mask_instance = has_instances ? observation.gt_instances[i] - 1 : -1;
    if (mask_instance >= 0 && mask_instance < static_cast<int>(frame.ground_truth.size()) &&
        frame.ground_truth[mask_instance].obj_id == label) {
      best = mask_instance;
    } else if (it->second.size() > 1) {
      double best_d = std::numeric_limits<double>::infinity();
      for (const int g : it->second) {
        const double d = (fields[g].row(num_keypoints).transpose() - p).squaredNorm();
        if (d < best_d) best_d = d, best = g;
      }
    }
    for (int f = 0; f <= num_keypoints; ++f) {
      t.offsets[f].row(i) = (p - fields[best].row(f).transpose()).cast<float>().transpose();
    }
  }
  return t;
}

void AugmentFrame(pipeline::Frame& frame, const pipeline::AugmentOptions& options, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto sym = [&](double a) { return (2.0 * unit(rng) - 1.0) * a; };
  if (!frame.rgb.empty() && frame.rgb.type() == CV_8UC3) {
    frame.rgb = frame.rgb.clone();  // never write into a buffer shared with the loader's cache
    // Random background: smooth colour noise (a coarse random image, upsampled) on label 0.
    if (!frame.label_map.empty() && unit(rng) < options.background_prob) {
      const int cells = 4 + static_cast<int>(unit(rng) * 12);
      cv::Mat coarse(cells, cells, CV_8UC3);
      for (int r = 0; r < cells; ++r) {
        for (int c = 0; c < cells; ++c) {
          coarse.at<cv::Vec3b>(r, c) = cv::Vec3b(static_cast<uchar>(unit(rng) * 255), static_cast<uchar>(unit(rng) * 255),
                                                 static_cast<uchar>(unit(rng) * 255));
        }
      }
      cv::Mat background;
      cv::resize(coarse, background, frame.rgb.size(), 0, 0, cv::INTER_LINEAR);
      background.copyTo(frame.rgb, frame.label_map == 0);
    }
    // Colour jitter: brightness and contrast on RGB, saturation and hue in HSV.
    const double brightness = 1.0 + sym(options.color_jitter);
    const double contrast = 1.0 + sym(options.color_jitter);
    const double saturation = 1.0 + sym(options.color_jitter);
    const double hue_turns = sym(options.hue_jitter);
    cv::Mat hsv;
    cv::cvtColor(frame.rgb, hsv, cv::COLOR_RGB2HSV_FULL);
    const int hue_shift = static_cast<int>(std::lround(hue_turns * 256.0));
    const double mean_v = cv::mean(hsv)[2];
    for (int r = 0; r < hsv.rows; ++r) {
      auto* px = hsv.ptr<cv::Vec3b>(r);
      for (int c = 0; c < hsv.cols; ++c) {
        px[c][0] = static_cast<uchar>((px[c][0] + hue_shift + 256) & 255);
        px[c][1] = cv::saturate_cast<uchar>(px[c][1] * saturation);
        px[c][2] = cv::saturate_cast<uchar>(((px[c][2] - mean_v) * contrast + mean_v) * brightness);
      }
    }
    cv::cvtColor(hsv, frame.rgb, cv::COLOR_HSV2RGB_FULL);
  }
  if (!frame.depth.empty() && frame.depth.type() == CV_32FC1 && options.depth_noise_m > 0) {
    frame.depth = frame.depth.clone();
    std::normal_distribution<float> noise(0.0f, static_cast<float>(options.depth_noise_m));
    for (int r = 0; r < frame.depth.rows; ++r) {
      float* d = frame.depth.ptr<float>(r);
      for (int c = 0; c < frame.depth.cols; ++c) {
        if (d[c] > 0) d[c] = std::max(1e-3f, d[c] + noise(rng));
      }
    }
  }
}

}  // namespace posevote::nn
