// Normals: the normalSpeed port against analytic normals of synthetic depth, its integer
// decisions (thresholds, border, invalid pixels) and bit-exact arithmetic, the metres wrapper,
// and PCL's integral-image normals on a tilted plane.
#include "posevote/geometry/normals.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "posevote/geometry/depth.h"

#include "frame_size.h"

namespace posevote::geometry {
namespace {

using testing::kCols;
using testing::kRows;
constexpr float kFx = 572.4114f;  // LineMOD's
constexpr float kFy = 573.57043f;

// depth_mm(u, v) = f(u, v) as uint16.
template <typename F>
cv::Mat DepthMm(F f) {
  cv::Mat d(kRows, kCols, CV_16UC1);
  for (int v = 0; v < kRows; ++v) {
    for (int u = 0; u < kCols; ++u) d.at<std::uint16_t>(v, u) = static_cast<std::uint16_t>(f(u, v));
  }
  return d;
}

cv::Mat Normals(const cv::Mat& depth_mm, const ReferenceNormalOptions& options = {}, int threads = 1) {
  auto n = ReferenceDepthNormalsMm(depth_mm, kFx, kFy, options, threads);
  EXPECT_TRUE(n.ok()) << n.status().ToString();
  return n.ok() ? n.value() : cv::Mat();
}

bool IsZero(const cv::Vec3f& n) { return n[0] == 0 && n[1] == 0 && n[2] == 0; }

// (0, 0, −1): x and y exactly 0; z = nz · (1 / |nz|) in float, which may be 1 ulp off −1.
::testing::AssertionResult FacesTheCamera(const cv::Vec3f& n) {
  if (n[0] == 0 && n[1] == 0 && std::abs(n[2] + 1.0f) <= std::numeric_limits<float>::epsilon()) {
    return ::testing::AssertionSuccess();
  }
  return ::testing::AssertionFailure() << "normal (" << n[0] << ", " << n[1] << ", " << n[2] << ")";
}

TEST(ReferenceNormals, RejectsWrongInput) {
  EXPECT_EQ(ReferenceDepthNormalsMm(cv::Mat(), kFx, kFy).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReferenceDepthNormalsMm(cv::Mat(10, 10, CV_32F), kFx, kFy).status().code(),
            util::StatusCode::kInvalidArgument);
  ReferenceNormalOptions bad;
  bad.kernel_radius_px = 0;
  EXPECT_EQ(ReferenceDepthNormalsMm(cv::Mat(10, 10, CV_16U), kFx, kFy, bad).status().code(),
            util::StatusCode::kInvalidArgument);
  const CameraIntrinsics camera{kFx, kFy, 320, 240, kCols, kRows};
  EXPECT_EQ(ReferenceNormals(cv::Mat(10, 10, CV_32F, cv::Scalar(1)), camera).status().code(),
            util::StatusCode::kInvalidArgument);
}

// On a depth ramp d = 300 + u + 2v (mm) the least squares over the ±5 px lattice are exact, so
// before the median n ∝ (fx·1, fy·2, −d) (n_z < 0: toward the camera); the expected value is
// that normal, filtered with a 3×3 median per channel as the reference does.
TEST(ReferenceNormals, RampGivesTheAnalyticNormalInTheInterior) {
  const cv::Mat depth = DepthMm([](int u, int v) { return 300 + u + 2 * v; });
  const cv::Mat n = Normals(depth);
  auto analytic = [](int u, int v) {
    const Eigen::Vector3d a(kFx * 1.0, kFy * 2.0, -(300.0 + u + 2 * v));
    return a.normalized();
  };
  for (int v = 7; v < kRows - 8; v += 3) {
    for (int u = 7; u < kCols - 8; u += 3) {
      for (int c = 0; c < 3; ++c) {
        std::array<double, 9> window;
        for (int k = 0; k < 9; ++k) window[k] = analytic(u + k % 3 - 1, v + k / 3 - 1)[c];
        std::nth_element(window.begin(), window.begin() + 4, window.end());
        // Tolerance: float rounding of the products and the normalisation.
        ASSERT_NEAR(n.at<cv::Vec3f>(v, u)[c], window[4], 1e-6) << u << "," << v << " channel " << c;
      }
      ASSERT_LT(n.at<cv::Vec3f>(v, u)[2], 0.0f);
    }
  }
}

// The loops run over r ≤ x < W − r − 1 (so the far border is 6 px), then the median keeps the
// 5 px near border and the 6 px far border at zero.
TEST(ReferenceNormals, BorderIsZero) {
  const cv::Mat n = Normals(DepthMm([](int u, int v) { return 300 + u + 2 * v; }));
  for (int v = 0; v < kRows; ++v) {
    for (int u = 0; u < kCols; ++u) {
      const bool border = u < 5 || v < 5 || u >= kCols - 6 || v >= kRows - 6;
      if (border) {
        ASSERT_TRUE(IsZero(n.at<cv::Vec3f>(v, u))) << u << "," << v;
      }
    }
  }
  EXPECT_FALSE(IsZero(n.at<cv::Vec3f>(240, 5)));
  EXPECT_FALSE(IsZero(n.at<cv::Vec3f>(240, kCols - 7)));
  EXPECT_FALSE(IsZero(n.at<cv::Vec3f>(5, 320)));
  EXPECT_FALSE(IsZero(n.at<cv::Vec3f>(kRows - 7, 320)));
}

// Bit-exact arithmetic: on d = 1000 + 2u the reference computes, in 64-bit integers,
// A = [150 0; 0 150] and b = [300, 0], so det = 22500, ddx = 45000, ddy = 0, then in float
// n = (fx·45000, fy·0, −22500·d) / sqrtf(nx² + ny² + nz²). A ramp in u only makes the 3×3 median
// return the centre value, so every interior pixel must equal that float expression exactly.
TEST(ReferenceNormals, ArithmeticIsBitExact) {
  const cv::Mat n = Normals(DepthMm([](int u, int) { return 1000 + 2 * u; }));
  for (int v = 7; v < kRows - 8; v += 11) {
    for (int u = 7; u < 490; ++u) {  // d < 2000 mm up to u = 499
      const long d = 1000 + 2 * u;
      const long det = 22500, ddx = 45000, ddy = 0;
      const float nx = static_cast<float>(kFx * ddx);
      const float ny = static_cast<float>(kFy * ddy);
      const float nz = static_cast<float>(-det * d);
      const float norm = std::sqrt(nx * nx + ny * ny + nz * nz);
      const float inv = 1.0f / norm;
      const cv::Vec3f& got = n.at<cv::Vec3f>(v, u);
      ASSERT_EQ(got[0], nx * inv) << u << "," << v;
      ASSERT_EQ(got[1], ny * inv) << u << "," << v;
      ASSERT_EQ(got[2], nz * inv) << u << "," << v;
    }
  }
}

// A neighbour counts only if |Δd| < 20 mm (strict). Across a 20 mm or 30 mm step the far side
// is left out and every normal stays (0, 0, −1); a 19 mm step is part of the surface and tilts
// the normals within 5 px of it, as does a 30 mm step once the threshold is 40 mm.
TEST(ReferenceNormals, DepthDiscontinuitiesAreExcluded) {
  auto step = [](int height_mm) {
    return DepthMm([height_mm](int u, int) { return u < 320 ? 1000 : 1000 + height_mm; });
  };
  auto tilted_columns = [](const cv::Mat& n) {
    int count = 0;
    for (int u = 6; u < kCols - 7; ++u) count += n.at<cv::Vec3f>(240, u)[0] != 0 ? 1 : 0;
    return count;
  };
  for (int height : {20, 30}) {
    const cv::Mat n = Normals(step(height));
    for (int v = 6; v < kRows - 7; v += 9) {
      for (int u = 6; u < kCols - 7; ++u) ASSERT_TRUE(FacesTheCamera(n.at<cv::Vec3f>(v, u))) << u << "," << v;
    }
  }
  const cv::Mat included = Normals(step(19));
  EXPECT_EQ(tilted_columns(included), 10);  // u = 315 … 324 see the step at ±5 px
  EXPECT_GT(included.at<cv::Vec3f>(240, 318)[0], 0.0f);
  ReferenceNormalOptions wide;
  wide.difference_threshold_mm = 40;
  EXPECT_EQ(tilted_columns(Normals(step(30), wide)), 10);
}

// Depth at or beyond 2000 mm gets no normal; 1999 mm does.
TEST(ReferenceNormals, DistanceThreshold) {
  const cv::Mat near = Normals(DepthMm([](int, int) { return 1999; }));
  const cv::Mat far = Normals(DepthMm([](int, int) { return 2000; }));
  EXPECT_TRUE(FacesTheCamera(near.at<cv::Vec3f>(240, 320)));
  EXPECT_EQ(cv::countNonZero(far.reshape(1)), 0);
}

// Invalid (0) pixels are not special-cased in the reference: d = 0 gives n_z = 0 and their
// valid neighbours differ by more than the threshold, so their normal is zero; the valid pixels
// around a hole ignore it. The 3×3 median then hands a hole's corner pixels (5 of 9 window
// pixels outside) the surrounding normal; along the hole's sides 6 of 9 are inside and it stays 0.
TEST(ReferenceNormals, InvalidPixelsGetNoNormal) {
  cv::Mat depth = DepthMm([](int, int) { return 1000; });
  depth(cv::Rect(300, 200, 40, 40)).setTo(0);
  const cv::Mat n = Normals(depth);
  for (int v = 200; v < 240; ++v) {
    for (int u = 300; u < 340; ++u) {
      const bool corner = (v == 200 || v == 239) && (u == 300 || u == 339);
      if (corner) {
        ASSERT_TRUE(FacesTheCamera(n.at<cv::Vec3f>(v, u))) << u << "," << v;
      } else {
        ASSERT_TRUE(IsZero(n.at<cv::Vec3f>(v, u))) << u << "," << v;
      }
    }
  }
  EXPECT_TRUE(FacesTheCamera(n.at<cv::Vec3f>(199, 299)));
  EXPECT_TRUE(FacesTheCamera(n.at<cv::Vec3f>(240, 340)));
}

TEST(ReferenceNormals, PointIntoSurfaceFlipsTheSign) {
  const cv::Mat depth = DepthMm([](int u, int v) { return 300 + u + 2 * v; });
  ReferenceNormalOptions into;
  into.point_into_surface = true;
  const cv::Mat out = Normals(depth);
  const cv::Mat in = Normals(depth, into);
  EXPECT_EQ(cv::countNonZero((in.reshape(1) != -out.reshape(1))), 0);
}

TEST(ReferenceNormals, ThreadCountDoesNotChangeTheResult) {
  std::mt19937 rng(2);
  std::uniform_int_distribution<int> noise(0, 30);
  const cv::Mat depth = DepthMm([&](int u, int v) { return 800 + u / 2 + v + noise(rng); });
  const cv::Mat one = Normals(depth, {}, 1);
  const cv::Mat two = Normals(depth, {}, 2);
  const cv::Mat seven = Normals(depth, {}, 7);
  EXPECT_EQ(cv::countNonZero(one.reshape(1) != two.reshape(1)), 0);
  EXPECT_EQ(cv::countNonZero(one.reshape(1) != seven.reshape(1)), 0);
}

// The port runs OpenCV's 3×3 median once on the interleaved image instead of once per plane as
// the reference does; that is the same computation per channel.
TEST(ReferenceNormals, InterleavedMedianEqualsPerPlaneMedian) {
  cv::Mat image(97, 131, CV_32FC3);
  cv::randu(image, cv::Scalar::all(-1), cv::Scalar::all(1));
  image(cv::Rect(0, 0, 131, 5)).setTo(cv::Scalar::all(0));
  cv::Mat interleaved;
  cv::medianBlur(image, interleaved, 3);
  std::vector<cv::Mat> planes;
  cv::split(image, planes);
  for (cv::Mat& p : planes) cv::medianBlur(p, p, 3);
  cv::Mat merged;
  cv::merge(planes, merged);
  EXPECT_EQ(cv::countNonZero(interleaved.reshape(1) != merged.reshape(1)), 0);
}

// The reference's own quantisations: LineMOD reads integer mm (d_m = mm / 1000); YCB-Video reads
// 0.1 mm and truncates d / 10. floor(d_m·1000 + 0.001) gives back both.
TEST(DepthMetresToMillimetres, ReproducesTheReferenceQuantisation) {
  cv::Mat m(1, 3001, CV_32F);
  for (int mm = 0; mm <= 3000; ++mm) m.at<float>(0, mm) = static_cast<float>(mm) / 1000.0f;
  cv::Mat out = DepthMetresToMillimetres(m);
  for (int mm = 0; mm <= 3000; ++mm) ASSERT_EQ(out.at<std::uint16_t>(0, mm), mm);
  cv::Mat tenth(1, 30001, CV_32F);
  for (int k = 0; k <= 30000; ++k) tenth.at<float>(0, k) = static_cast<float>(k) / 10000.0f;
  out = DepthMetresToMillimetres(tenth);
  for (int k = 0; k <= 30000; ++k) ASSERT_EQ(out.at<std::uint16_t>(0, k), k / 10) << k;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const cv::Mat odd = (cv::Mat_<float>(1, 5) << -0.5f, nan, inf, 70.0f, 65.5349f);
  out = DepthMetresToMillimetres(odd);
  EXPECT_EQ(out.at<std::uint16_t>(0, 0), 0);
  EXPECT_EQ(out.at<std::uint16_t>(0, 1), 0);
  EXPECT_EQ(out.at<std::uint16_t>(0, 2), 65535);
  EXPECT_EQ(out.at<std::uint16_t>(0, 3), 65535);
  EXPECT_EQ(out.at<std::uint16_t>(0, 4), 65534);
}

// A plane through (0, 0, 1 m) with unit normal n (n_z < 0), seen by a pinhole camera.
struct TiltedPlane {
  CameraIntrinsics camera{kFx, kFy, 325.26, 242.05, kCols, kRows};
  Eigen::Vector3d normal = Eigen::Vector3d(0.5, -0.35, -1.0).normalized();
  cv::Mat DepthM() const {
    cv::Mat d(kRows, kCols, CV_32F);
    const double offset = normal.dot(Eigen::Vector3d(0, 0, 1.0));
    for (int v = 0; v < kRows; ++v) {
      for (int u = 0; u < kCols; ++u) {
        const Eigen::Vector3d ray((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
        d.at<float>(v, u) = static_cast<float>(offset / normal.dot(ray));
      }
    }
    return d;
  }
};

Eigen::Vector3d MeanNormal(const cv::Mat& n, const cv::Rect& window) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int v = window.y; v < window.y + window.height; ++v) {
    for (int u = window.x; u < window.x + window.width; ++u) {
      const cv::Vec3f& x = n.at<cv::Vec3f>(v, u);
      sum += Eigen::Vector3d(x[0], x[1], x[2]);
    }
  }
  return sum.normalized();
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / M_PI;
}

// Near the principal point the reference's normal is the plane's (it drops terms in
// (u − cx)/fx); the mean over a window averages out the 1 mm quantisation. PCL's integral image
// normals work on the float point cloud and match the plane everywhere inside.
TEST(Normals, TiltedPlaneReferenceAndPclAgreeWithTheTruth) {
  const TiltedPlane plane;
  const cv::Mat depth = plane.DepthM();
  auto reference = ReferenceNormals(depth, plane.camera);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  const cv::Rect centre(305, 222, 41, 41);
  // Tolerance: 1 mm depth steps over ±5 px on a ≈ 1 mm/px slope.
  EXPECT_LT(AngleDeg(MeanNormal(reference.value(), centre), plane.normal), 1.0);

  auto xyz = BackProject(depth, plane.camera);
  ASSERT_TRUE(xyz.ok());
  auto pcl = PclIntegralImageNormals(xyz.value());
  ASSERT_TRUE(pcl.ok()) << pcl.status().ToString();
  int checked = 0;
  for (int v = 20; v < kRows - 20; v += 5) {
    for (int u = 20; u < kCols - 20; u += 5) {
      const cv::Vec3f& n = pcl.value().at<cv::Vec3f>(v, u);
      // Tolerance: float coordinates, integral-image sums over ≈ 10 px.
      ASSERT_LT(AngleDeg(Eigen::Vector3d(n[0], n[1], n[2]), plane.normal), 0.05) << u << "," << v;
      ++checked;
    }
  }
  EXPECT_GT(checked, 10000);
  EXPECT_LT(AngleDeg(MeanNormal(pcl.value(), centre), MeanNormal(reference.value(), centre)), 1.0);
}

TEST(Normals, PclLeavesInvalidPixelsZero) {
  const TiltedPlane plane;
  cv::Mat depth = plane.DepthM();
  depth(cv::Rect(100, 100, 50, 50)).setTo(0);
  const cv::Mat xyz = BackProject(depth, plane.camera).value();
  const cv::Mat n = PclIntegralImageNormals(xyz).value();
  for (int v = 100; v < 150; ++v) {
    for (int u = 100; u < 150; ++u) ASSERT_TRUE(IsZero(n.at<cv::Vec3f>(v, u))) << u << "," << v;
  }
  EXPECT_TRUE(IsZero(n.at<cv::Vec3f>(0, 0)));
  EXPECT_EQ(PclIntegralImageNormals(cv::Mat(4, 4, CV_32F)).status().code(), util::StatusCode::kInvalidArgument);
}

TEST(Normals, GatherPicksRowsByFlatPixelIndex) {
  cv::Mat map(3, 4, CV_32FC3);
  for (int p = 0; p < 12; ++p) map.at<cv::Vec3f>(p / 4, p % 4) = cv::Vec3f(p, -p, 0.5f * p);
  Eigen::VectorXi index(3);
  index << 0, 7, 11;
  const Points3f got = GatherNormals(map, index);
  ASSERT_EQ(got.rows(), 3);
  EXPECT_EQ(got(1, 0), 7.0f);
  EXPECT_EQ(got(1, 1), -7.0f);
  EXPECT_EQ(got(2, 2), 5.5f);
}

}  // namespace
}  // namespace posevote::geometry
