// Surface normals from a depth image, as organised CV_32FC3 maps (nx, ny, nz) in the camera
// frame (x right, y down, z forward), one per pixel, (0, 0, 0) where there is none:
//   - the reference routine of [FFB6D]/[DFTr]: a bit-exact port of normalSpeed's
//     `depth_normal` (hfutcgncas/normalSpeed, normal.cpp at 2e73483; docs/references.md §6 item 7);
//   - PCL's integral-image normal estimation on the organised cloud, as an alternative.
// Selected in the config by `preprocess.normals: reference | pcl | none`.
#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::geometry {

// The reference call is depth_normal(depth_mm, fx, fy, 5, 2000, 20, False).
struct ReferenceNormalOptions {
  int kernel_radius_px = 5;          // the 8 neighbours sit at ±r pixels (normalSpeed's kernel_size)
  int distance_threshold_mm = 2000;  // pixels with depth ≥ this get a zero normal
  int difference_threshold_mm = 20;  // a neighbour counts only if |Δd| < this
  bool point_into_surface = false;   // true: flip to n_z ≥ 0; the reference keeps n_z ≤ 0
};

// The port, on the reference's own inputs: depth_mm is CV_16UC1 in millimetres, fx and fy in
// pixels (float, as the Python binding passes them). For each pixel (x, y) with
// r ≤ x < W − r − 1 and r ≤ y < H − r − 1 (the reference's loop bounds: the far border is one
// pixel wider) and depth d < distance_threshold_mm, the 8 neighbours at (±r, 0, ±r) offsets whose
// depth differs by less than difference_threshold_mm give, in 64-bit integer arithmetic,
//   A = Σ f·[i², ij; ij, j²],  b = Σ f·δ·[i, j],  det = A00·A11 − A01²,
//   ddx = A11·b0 − A01·b1,  ddy = A00·b1 − A01·b0,
// then in float n = (fx·ddx, fy·ddy, −det·d) / ‖·‖ (zero if the norm is 0, e.g. no neighbour
// counted). Pixels outside the bounds or at or beyond the distance threshold are zero — this
// includes invalid (d = 0) pixels only by the arithmetic: d = 0 makes n_z = 0, and a zero
// pixel's valid neighbours all differ by more than the threshold. Finally each channel is
// filtered with OpenCV's 3×3 median (replicated border), as the reference does. Up to a positive
// factor n = (fx·∂d/∂u, fy·∂d/∂v, −d): the reference drops the (u − cx)/fx and (v − cy)/fy terms of
// the exact normal's z component, so it equals the true surface normal only near the principal
// point. No sign flip (point_into_surface = false): n_z ≤ 0, pointing toward the camera.
// The integer and float operations follow the reference expression by expression and the median
// is the same OpenCV call, so on the same OpenCV and a target without FMA contraction the results
// should be bit-identical to the reference's. The tests check them against the reference's
// expressions evaluated by hand, not against a build of normalSpeed (a Python extension).
// Errors: kInvalidArgument for a wrong type or non-positive kernel radius.
// Thread-safety: reentrant; rows are split over num_threads threads (std::thread; results do
// not depend on the count). Memory: keeps one CV_32FC3 scratch image per calling thread between
// calls (fresh pages per frame cost more than the loop). Complexity: O(H·W).
util::Result<cv::Mat> ReferenceDepthNormalsMm(const cv::Mat& depth_mm, float fx, float fy,
                                              const ReferenceNormalOptions& options = {}, int num_threads = 1);

// Metres → the reference's uint16 millimetres: floor(d·1000 + 0.001), clamped to [0, 65535]
// (+∞ gives 65535); 0 for NaN and non-positive depths. The +0.001 mm undoes float rounding, so depth that
// came from integer millimetres (LineMOD, d/1000) or from 0.1 mm (YCB-Video, whose loader
// truncates d_0.1mm / 10) gives the same integers as the reference's conversions.
cv::Mat DepthMetresToMillimetres(const cv::Mat& depth_m);
// The same into `depth_mm` (reallocated only if its size or type differs).
void DepthMetresToMillimetres(const cv::Mat& depth_m, cv::Mat& depth_mm);

// The reference routine on a CV_32FC1 depth map in metres: DepthMetresToMillimetres, then
// ReferenceDepthNormalsMm with fx, fy of `camera` rounded to float.
// Errors: kInvalidArgument for a wrong type, a size that differs from the camera's, or
// non-positive focal lengths.
util::Result<cv::Mat> ReferenceNormals(const cv::Mat& depth_m, const CameraIntrinsics& camera,
                                       const ReferenceNormalOptions& options = {}, int num_threads = 1);

// pcl::IntegralImageNormalEstimation's methods (see PCL's documentation).
enum class PclNormalMethod { kAverage3dGradient, kCovarianceMatrix, kAverageDepthChange };

struct PclNormalOptions {
  PclNormalMethod method = PclNormalMethod::kAverage3dGradient;
  float max_depth_change_factor = 0.02f;  // depth-dependent smoothing border threshold (PCL's unit: m per m)
  float normal_smoothing_size = 10.0f;    // smoothing window, pixels
};

// PCL's integral-image normals on the organised cloud of `xyz_map` (CV_32FC3, metres, camera
// frame, (0, 0, 0) = invalid, as BackProject writes it). PCL orients each normal toward the
// viewpoint at the camera origin, so n·p ≤ 0 and in practice n_z ≤ 0, the reference's convention.
// Pixels where PCL gives no normal (NaN: invalid points, depth edges, the border) are zero.
// Errors: kInvalidArgument for an empty map or a wrong type.
// Thread-safety: reentrant. Memory: keeps PCL's estimator, cloud and output per calling thread
// between calls (≈ 35 MB at 640×480; PCL then reuses its integral images). Complexity: O(H·W),
// single-threaded.
util::Result<cv::Mat> PclIntegralImageNormals(const cv::Mat& xyz_map, const PclNormalOptions& options = {});

// Rows of a CV_32FC3 normal map at flat pixel indices (row·width + column): N × 3.
// PV_CHECKs the type and that every index is inside the map.
Points3f GatherNormals(const cv::Mat& normal_map, const Eigen::Ref<const Eigen::VectorXi>& pixel_index);

}  // namespace posevote::geometry
