#include "posevote/geometry/normals.h"

#include <pcl/features/integral_image_normal.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "posevote/util/parallel_for.h"

namespace posevote::geometry {

namespace {

constexpr int kRowChunk = 16;  // rows per work chunk

// Per-thread buffers kept between calls (see the header). Functions, so that each call site takes
// one reference and the worker threads use the caller's buffer through it.
cv::Mat& ThreadScratch() {
  thread_local cv::Mat scratch;
  return scratch;
}
cv::Mat& ThreadDepthMm() {
  thread_local cv::Mat depth_mm;
  return depth_mm;
}

// PCL's estimator keeps its integral images between calls when the size does not change. With a
// fresh estimator, cloud and output per frame, allocating, zeroing and faulting in their ≈ 35 MB
// took most of the time (≈ 190 ms CPU per 640×480 frame on the build VM, against 20–65 ms
// reused; PCL still allocates ≈ 11 MB per call itself).
using Estimator = pcl::IntegralImageNormalEstimation<pcl::PointXYZ, pcl::Normal>;
struct PclWorkspace {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  pcl::PointCloud<pcl::Normal> normals;
  Estimator estimator;
};
PclWorkspace& ThreadPclWorkspace() {
  thread_local PclWorkspace workspace;
  return workspace;
}

// normalSpeed's accumBilateral: one neighbour at pixel offset (i, j) with depth difference
// delta enters the normal equations if |delta| < threshold. `long` as in the reference (64-bit here).
inline void AccumulateNeighbour(long delta, long i, long j, long* a, long* b, int threshold) {
  const long f = std::abs(delta) < threshold ? 1 : 0;
  const long fi = f * i;
  const long fj = f * j;
  a[0] += fi * i;
  a[1] += fi * j;
  a[3] += fj * j;
  b[0] += fi * delta;
  b[1] += fj * delta;
}

}  // namespace

util::Result<cv::Mat> ReferenceDepthNormalsMm(const cv::Mat& depth_mm, float fx, float fy,
                                              const ReferenceNormalOptions& options, int num_threads) {
  if (depth_mm.empty() || depth_mm.type() != CV_16UC1) {
    return util::InvalidArgument("reference normals need a non-empty CV_16UC1 depth map (millimetres)");
  }
  if (options.kernel_radius_px <= 0) return util::InvalidArgument("kernel_radius_px must be positive");
  const int width = depth_mm.cols;
  const int height = depth_mm.rows;
  const int r = options.kernel_radius_px;
  const long distance_threshold = options.distance_threshold_mm;
  const int difference_threshold = options.difference_threshold_mm;
  const bool flip = options.point_into_surface;
  // The normals before the median, interleaved.
  cv::Mat& raw = ThreadScratch();
  raw.create(depth_mm.size(), CV_32FC3);
  // The loop below writes every pixel it reaches; the border it does not reach is zeroed here.
  const cv::Vec3f zero(0, 0, 0);
  const int inner_end = std::max(r, width - r - 1);  // first column after the loop's range
  for (int y = 0; y < height; ++y) {
    auto* row = raw.ptr<cv::Vec3f>(y);
    if (y < r || y >= height - r - 1) {
      std::fill(row, row + width, zero);
    } else {
      std::fill(row, row + std::min(r, width), zero);
      std::fill(row + inner_end, row + width, zero);
    }
  }

  util::ParallelFor(height - 2 * r - 1, kRowChunk, num_threads, [&](int begin, int end) {
    for (int y = r + begin; y < r + end; ++y) {
      const auto* up = depth_mm.ptr<std::uint16_t>(y - r);
      const auto* mid = depth_mm.ptr<std::uint16_t>(y);
      const auto* down = depth_mm.ptr<std::uint16_t>(y + r);
      auto* out = raw.ptr<cv::Vec3f>(y);
      for (int x = r; x < width - r - 1; ++x) {
        const long d = mid[x];
        if (d >= distance_threshold) {
          out[x] = zero;
          continue;
        }
        long a[4] = {0, 0, 0, 0};
        long b[2] = {0, 0};
        AccumulateNeighbour(up[x - r] - d, -r, -r, a, b, difference_threshold);
        AccumulateNeighbour(up[x] - d, 0, -r, a, b, difference_threshold);
        AccumulateNeighbour(up[x + r] - d, +r, -r, a, b, difference_threshold);
        AccumulateNeighbour(mid[x - r] - d, -r, 0, a, b, difference_threshold);
        AccumulateNeighbour(mid[x + r] - d, +r, 0, a, b, difference_threshold);
        AccumulateNeighbour(down[x - r] - d, -r, +r, a, b, difference_threshold);
        AccumulateNeighbour(down[x] - d, 0, +r, a, b, difference_threshold);
        AccumulateNeighbour(down[x + r] - d, +r, +r, a, b, difference_threshold);

        const long det = a[0] * a[3] - a[1] * a[1];
        const long ddx = a[3] * b[0] - a[1] * b[1];
        const long ddy = -a[1] * b[0] + a[0] * b[1];
        float nx = static_cast<float>(fx * ddx);
        float ny = static_cast<float>(fy * ddy);
        float nz = static_cast<float>(-det * d);
        if (nz < 0 && flip) {
          nx *= -1;
          ny *= -1;
          nz *= -1;
        }
        const float norm = std::sqrt(nx * nx + ny * ny + nz * nz);
        if (norm > 0) {
          const float inv = 1.0f / norm;
          out[x] = cv::Vec3f(nx * inv, ny * inv, nz * inv);
        } else {
          out[x] = zero;  // no neighbour counted, or d = 0 with every neighbour left out
        }
      }
    }
  });

  // The reference filters the three planes with medianBlur(·, 3) and merges them; OpenCV's 3×3
  // median works per channel on an interleaved image, with the same values (min/max networks).
  cv::Mat normals;
  cv::medianBlur(raw, normals, 3);
  return normals;
}

cv::Mat DepthMetresToMillimetres(const cv::Mat& depth_m) {
  cv::Mat mm;
  DepthMetresToMillimetres(depth_m, mm);
  return mm;
}

void DepthMetresToMillimetres(const cv::Mat& depth_m, cv::Mat& mm) {
  PV_CHECK(depth_m.type() == CV_32FC1);
  mm.create(depth_m.size(), CV_16UC1);
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* in = depth_m.ptr<float>(r);
    auto* out = mm.ptr<std::uint16_t>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      // For v > 0 the truncating conversion is the floor; NaN fails every comparison and lands on 0.
      const double v = static_cast<double>(in[c]) * 1000.0 + 1e-3;
      out[c] = v > 0 ? static_cast<std::uint16_t>(v < 65535.0 ? static_cast<int>(v) : 65535) : 0;
    }
  }
}

util::Result<cv::Mat> ReferenceNormals(const cv::Mat& depth_m, const CameraIntrinsics& camera,
                                       const ReferenceNormalOptions& options, int num_threads) {
  if (depth_m.empty() || depth_m.type() != CV_32FC1) return util::InvalidArgument("depth must be CV_32FC1 (metres)");
  if (depth_m.cols != camera.width || depth_m.rows != camera.height) {
    return util::InvalidArgument("depth is " + std::to_string(depth_m.cols) + "x" + std::to_string(depth_m.rows) +
                                 " but the camera is " + std::to_string(camera.width) + "x" +
                                 std::to_string(camera.height));
  }
  if (!(camera.fx > 0) || !(camera.fy > 0)) return util::InvalidArgument("camera focal lengths must be positive");
  cv::Mat& depth_mm = ThreadDepthMm();
  DepthMetresToMillimetres(depth_m, depth_mm);
  return ReferenceDepthNormalsMm(depth_mm, static_cast<float>(camera.fx), static_cast<float>(camera.fy), options,
                                 num_threads);
}

util::Result<cv::Mat> PclIntegralImageNormals(const cv::Mat& xyz_map, const PclNormalOptions& options) {
  if (xyz_map.empty() || xyz_map.type() != CV_32FC3) {
    return util::InvalidArgument("PCL normals need a non-empty CV_32FC3 xyz map (metres)");
  }
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  PclWorkspace& ws = ThreadPclWorkspace();
  pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud = ws.cloud;
  if (cloud == nullptr || static_cast<int>(cloud->width) != xyz_map.cols ||
      static_cast<int>(cloud->height) != xyz_map.rows) {
    cloud = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>(xyz_map.cols, xyz_map.rows);
  }
  cloud->is_dense = false;
  for (int r = 0; r < xyz_map.rows; ++r) {
    const auto* in = xyz_map.ptr<cv::Vec3f>(r);
    for (int c = 0; c < xyz_map.cols; ++c) {
      pcl::PointXYZ& p = cloud->at(c, r);
      if (in[c][2] > 0) {
        p.x = in[c][0];
        p.y = in[c][1];
        p.z = in[c][2];
      } else {
        p.x = p.y = p.z = kNaN;
      }
    }
  }
  Estimator& estimator = ws.estimator;
  switch (options.method) {
    case PclNormalMethod::kAverage3dGradient:
      estimator.setNormalEstimationMethod(Estimator::AVERAGE_3D_GRADIENT);
      break;
    case PclNormalMethod::kCovarianceMatrix:
      estimator.setNormalEstimationMethod(Estimator::COVARIANCE_MATRIX);
      break;
    case PclNormalMethod::kAverageDepthChange:
      estimator.setNormalEstimationMethod(Estimator::AVERAGE_DEPTH_CHANGE);
      break;
  }
  estimator.setMaxDepthChangeFactor(options.max_depth_change_factor);
  estimator.setNormalSmoothingSize(options.normal_smoothing_size);
  estimator.setInputCloud(cloud);
  pcl::PointCloud<pcl::Normal>& normals = ws.normals;
  estimator.compute(normals);

  cv::Mat out = cv::Mat::zeros(xyz_map.size(), CV_32FC3);
  for (int r = 0; r < xyz_map.rows; ++r) {
    auto* o = out.ptr<cv::Vec3f>(r);
    for (int c = 0; c < xyz_map.cols; ++c) {
      const pcl::Normal& n = normals.at(c, r);
      if (std::isfinite(n.normal_x) && std::isfinite(n.normal_y) && std::isfinite(n.normal_z)) {
        o[c] = cv::Vec3f(n.normal_x, n.normal_y, n.normal_z);
      }
    }
  }
  return out;
}

Points3f GatherNormals(const cv::Mat& normal_map, const Eigen::Ref<const Eigen::VectorXi>& pixel_index) {
  PV_CHECK(normal_map.type() == CV_32FC3);
  const int num_pixels = normal_map.rows * normal_map.cols;
  Points3f out(pixel_index.size(), 3);
  for (Eigen::Index i = 0; i < pixel_index.size(); ++i) {
    const int p = pixel_index[i];
    PV_CHECK_MSG(p >= 0 && p < num_pixels, "pixel index " << p << " outside a map of " << num_pixels << " pixels");
    const cv::Vec3f& n = normal_map.at<cv::Vec3f>(p / normal_map.cols, p % normal_map.cols);
    out.row(i) << n[0], n[1], n[2];
  }
  return out;
}

}  // namespace posevote::geometry
