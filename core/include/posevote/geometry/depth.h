// Depth → points: back-projection with the reference pinhole convention and seeded sampling of
// valid pixels (docs/references.md §3.4, §6 items 3 and 8).
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "posevote/geometry/types.h"
#include "posevote/util/status.h"

namespace posevote::geometry {

// Depth values at or below this are invalid (the reference uses depth > 1e-6).
inline constexpr float kMinValidDepthM = 1e-6f;

// depth: CV_32FC1 in metres (0 = invalid), size camera.height × camera.width.
// Returns CV_32FC3 (X, Y, Z) per pixel, camera frame, metres; (0, 0, 0) where depth is invalid:
//   X = (u − cx)·Z / fx,  Y = (v − cy)·Z / fy,  u = column, v = row (no half-pixel offset).
// Errors: kInvalidArgument for a wrong type, a size that differs from the camera's, or
// non-positive focal lengths.
util::Result<cv::Mat> BackProject(const cv::Mat& depth, const CameraIntrinsics& camera);

// Indices (row · width + column) of `num_points` valid pixels of `depth`: uniformly without
// replacement; when there are fewer valid pixels than num_points the valid set is repeated
// ("wrap" padding) to length num_points; then one shuffle. Deterministic for a given seed.
// Errors: kDegenerate when there is no valid pixel.
util::Result<std::vector<int>> SampleValidPixels(const cv::Mat& depth, int num_points, std::uint64_t seed);

}  // namespace posevote::geometry
