// Depth hole filling [Ku2018]: properties with known truth. Depths 1.0, 2.0 and 2.5 m invert to
// 2.0, 1.0 and 0.5 (powers of two), so averaging filters reproduce them exactly and the tests
// can ask for exact equality where the reference's filters see a constant neighbourhood.
#include "posevote/geometry/fill.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <random>

#include "frame_size.h"

namespace posevote::geometry {
namespace {

using testing::kCols;
using testing::kRows;

cv::Mat Constant(float depth_m) { return cv::Mat(kRows, kCols, CV_32F, cv::Scalar(depth_m)); }

cv::Mat Fill(const cv::Mat& depth) {
  auto filled = FillDepthHoles(depth);
  EXPECT_TRUE(filled.ok()) << filled.status().ToString();
  return filled.ok() ? filled.value() : cv::Mat();
}

int CountNotEqual(const cv::Mat& a, float value) { return cv::countNonZero(a != value); }

// The first row with a non-zero value in column c (rows if none).
int TopRow(const cv::Mat& m, int c) {
  for (int r = 0; r < m.rows; ++r) {
    if (m.at<float>(r, c) != 0) return r;
  }
  return m.rows;
}

TEST(FillDepthHoles, RejectsWrongInput) {
  EXPECT_EQ(FillDepthHoles(cv::Mat()).status().code(), util::StatusCode::kInvalidArgument);
  EXPECT_EQ(FillDepthHoles(cv::Mat(4, 4, CV_16U, cv::Scalar(1000))).status().code(),
            util::StatusCode::kInvalidArgument);
}

// (a) No holes: every step of the reference maps a constant region to itself.
TEST(FillDepthHoles, ConstantPlaneStaysExactlyConstant) {
  for (float depth : {1.0f, 2.0f, 2.5f}) {
    const cv::Mat out = Fill(Constant(depth));
    EXPECT_EQ(CountNotEqual(out, depth), 0) << "depth " << depth;
  }
}

// (a) continued: without holes the map still changes, as the reference's does, because the
// per-range dilation is a minimum filter on depth within each bin: a nearer plateau grows by the
// near kernel's arm (3 px) into a farther one. Away from the step nothing changes.
TEST(FillDepthHoles, HoleFreeStepGrowsTheNearerSideOnly) {
  cv::Mat depth = Constant(2.0f);
  depth.colRange(0, 320).setTo(1.0f);  // near on the left, medium on the right
  const cv::Mat out = Fill(depth);
  for (int r = 0; r < kRows; r += 7) {
    for (int c = 0; c < 310; ++c) ASSERT_EQ(out.at<float>(r, c), 1.0f) << r << "," << c;
    for (int c = 330; c < kCols; ++c) ASSERT_EQ(out.at<float>(r, c), 2.0f) << r << "," << c;
    // The bilateral filter blends across the moved edge, so only "nearer than before" is exact.
    for (int c = 320; c < 323; ++c) EXPECT_LT(out.at<float>(r, c), 1.5f) << r << "," << c;
  }
}

// (b) Holes inside a constant plane, up to 30 px wide, are filled with exactly that depth.
TEST(FillDepthHoles, HolesInAConstantPlaneTakeItsDepth) {
  cv::Mat depth = Constant(1.0f);
  std::mt19937 rng(11);
  std::bernoulli_distribution drop(0.15);
  for (int r = 0; r < kRows; ++r) {
    for (int c = 0; c < kCols; ++c) {
      if (drop(rng)) depth.at<float>(r, c) = 0;
    }
  }
  depth(cv::Rect(100, 200, 30, 30)).setTo(0);  // a block
  depth(cv::Rect(300, 50, 3, 400)).setTo(0);   // a thin vertical slit
  depth(cv::Rect(400, 300, 200, 4)).setTo(0);  // a horizontal slit
  ASSERT_GT(cv::countNonZero(depth == 0), 45000);
  const cv::Mat out = Fill(depth);
  EXPECT_EQ(CountNotEqual(out, 1.0f), 0);
}

// (b) continued: from each side of a hole the fill reaches 3 px (the near cross's arm) + 4 px
// (the 9×9 dilation) + 6 × 2 px (the 5×5 passes) = 19 px; the middle of a wider hole stays empty.
TEST(FillDepthHoles, FillReachesNineteenPixelsFromEachSide) {
  cv::Mat depth = Constant(1.0f);
  depth.colRange(300, 360).setTo(0);  // 60 columns, full height
  const cv::Mat out = Fill(depth);
  for (int r = 0; r < kRows; r += 5) {
    for (int c = 0; c <= 316; ++c) ASSERT_EQ(out.at<float>(r, c), 1.0f) << r << "," << c;
    for (int c = 319; c < 341; ++c) ASSERT_EQ(out.at<float>(r, c), 0.0f) << r << "," << c;
    for (int c = 343; c < kCols; ++c) ASSERT_EQ(out.at<float>(r, c), 1.0f) << r << "," << c;
    // Within the bilateral filter's radius of the rest of the hole, the empty pixels weigh in
    // with e^-8 of the spatial weight (colour difference 2 m against σ = 0.5 m).
    for (int c : {317, 318, 341, 342}) EXPECT_NEAR(out.at<float>(r, c), 1.0f, 1e-2f) << r << "," << c;
  }
}

// (c) Nothing is extrapolated above a column's top valid row, holes below it are filled.
TEST(FillDepthHoles, NoExtrapolationAboveTheTopRow) {
  cv::Mat depth = Constant(2.5f);  // far: the 3×3 cross raises the top row by one pixel
  for (int c = 0; c < kCols; ++c) {
    const int top = 150 + (c / 80) * 20;  // a staircase of top rows
    depth.col(c).rowRange(0, top).setTo(0);
  }
  std::mt19937 rng(5);
  std::bernoulli_distribution drop(0.1);
  for (int r = 0; r < kRows; ++r) {
    for (int c = 0; c < kCols; ++c) {
      if (r > 300 && drop(rng)) depth.at<float>(r, c) = 0;
    }
  }
  const cv::Mat out = Fill(depth);
  for (int c = 0; c < kCols; ++c) {
    const int top = 150 + (c / 80) * 20;
    const int inner = c % 80;
    if (inner < 3 || inner > 76) continue;  // the cross's side arm reaches across a stair step
    ASSERT_EQ(TopRow(out, c), top - 1) << "column " << c;
  }
  EXPECT_EQ(cv::countNonZero(out.rowRange(301, kRows) == 0), 0);
}

// (d) The first dilation's kernel depends on the range: near (≤ 1 m) 7×7 cross, medium (≤ 2 m)
// 5×5, far 3×3. Seen as how far each stripe's top row moves up: 3, 2 and 1 pixels.
TEST(FillDepthHoles, DilationKernelDependsOnTheRange) {
  cv::Mat depth = cv::Mat::zeros(kRows, kCols, CV_32F);
  depth(cv::Rect(0, 200, 213, kRows - 200)).setTo(1.0f);
  depth(cv::Rect(213, 200, 213, kRows - 200)).setTo(2.0f);
  depth(cv::Rect(426, 200, kCols - 426, kRows - 200)).setTo(2.5f);
  const cv::Mat out = Fill(depth);
  for (int c = 10; c < 203; ++c) ASSERT_EQ(TopRow(out, c), 197) << "near, column " << c;
  for (int c = 223; c < 416; ++c) ASSERT_EQ(TopRow(out, c), 198) << "medium, column " << c;
  for (int c = 436; c < kCols - 10; ++c) ASSERT_EQ(TopRow(out, c), 199) << "far, column " << c;
  // Well inside each stripe the depth is untouched.
  EXPECT_EQ(out.at<float>(300, 100), 1.0f);
  EXPECT_EQ(out.at<float>(300, 320), 2.0f);
  EXPECT_EQ(out.at<float>(300, 530), 2.5f);
}

// The thresholds are the reference's: 0.01 m is still empty; a pixel beyond max_depth_m that
// nothing overwrites ends invalid (0) rather than the reference's negative residue.
TEST(FillDepthHoles, ThresholdsAndOutOfRangeInput) {
  cv::Mat depth = cv::Mat::zeros(kRows, kCols, CV_32F);
  depth.setTo(0.01f);
  depth(cv::Rect(200, 200, 100, 100)).setTo(3.5f);
  const cv::Mat out = Fill(depth);
  EXPECT_EQ(cv::countNonZero(out), 0);
}

TEST(FillDepthHoles, IsDeterministicAndLeavesItsInputAlone) {
  cv::Mat depth = Constant(1.0f);
  depth(cv::Rect(50, 60, 20, 20)).setTo(0);
  depth(cv::Rect(400, 60, 50, 200)).setTo(1.7f);
  const cv::Mat copy = depth.clone();
  const cv::Mat a = Fill(depth);
  const cv::Mat b = Fill(depth);
  EXPECT_EQ(cv::countNonZero(a != b), 0);
  EXPECT_EQ(cv::countNonZero(depth != copy), 0);
}

}  // namespace
}  // namespace posevote::geometry
