#include "posevote/geometry/depth.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/core.hpp>

namespace posevote::geometry {

util::Result<cv::Mat> BackProject(const cv::Mat& depth, const CameraIntrinsics& camera) {
  if (depth.type() != CV_32FC1) return util::InvalidArgument("depth must be CV_32FC1 (metres)");
  if (depth.cols != camera.width || depth.rows != camera.height) {
    return util::InvalidArgument("depth is " + std::to_string(depth.cols) + "x" + std::to_string(depth.rows) +
                                 " but the camera is " + std::to_string(camera.width) + "x" +
                                 std::to_string(camera.height));
  }
  if (!(camera.fx > 0) || !(camera.fy > 0)) return util::InvalidArgument("camera focal lengths must be positive");
  cv::Mat xyz(depth.rows, depth.cols, CV_32FC3, cv::Scalar::all(0));
  for (int v = 0; v < depth.rows; ++v) {
    const float* d = depth.ptr<float>(v);
    auto* out = xyz.ptr<cv::Vec3f>(v);
    for (int u = 0; u < depth.cols; ++u) {
      const float z = d[u];
      if (!(z > kMinValidDepthM) || !std::isfinite(z)) continue;
      out[u] = cv::Vec3f(static_cast<float>((u - camera.cx) * z / camera.fx),
                         static_cast<float>((v - camera.cy) * z / camera.fy), z);
    }
  }
  return xyz;
}

util::Result<std::vector<int>> SampleValidPixels(const cv::Mat& depth, int num_points, std::uint64_t seed) {
  if (depth.type() != CV_32FC1) return util::InvalidArgument("depth must be CV_32FC1 (metres)");
  if (num_points <= 0) return util::InvalidArgument("num_points must be positive");
  std::vector<int> valid;
  for (int v = 0; v < depth.rows; ++v) {
    const float* d = depth.ptr<float>(v);
    for (int u = 0; u < depth.cols; ++u) {
      if (d[u] > kMinValidDepthM && std::isfinite(d[u])) valid.push_back(v * depth.cols + u);
    }
  }
  if (valid.empty()) return util::Degenerate("the depth image has no valid pixel");
  std::mt19937_64 rng(seed);
  std::vector<int> chosen;
  if (static_cast<int>(valid.size()) >= num_points) {
    // Partial Fisher-Yates: the first num_points entries are a uniform sample without replacement.
    for (int i = 0; i < num_points; ++i) {
      std::uniform_int_distribution<std::size_t> pick(i, valid.size() - 1);
      std::swap(valid[i], valid[pick(rng)]);
    }
    chosen.assign(valid.begin(), valid.begin() + num_points);
  } else {
    chosen.reserve(num_points);
    for (int i = 0; i < num_points; ++i) chosen.push_back(valid[i % valid.size()]);
  }
  std::shuffle(chosen.begin(), chosen.end(), rng);
  return chosen;
}

}  // namespace posevote::geometry
