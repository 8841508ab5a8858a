// Depth hole filling: the multi-scale morphological depth completion of [Ku2018]
// (J. Ku, A. Harakeh, S. Waslander, "In Defense of Classical Image Processing: Fast Depth
// Completion on the CPU", CRV 2018; ip_basic `fill_in_multiscale`), with the parameters that
// [FFB6D] and [PVN3D] use for YCB-Video (`depth_map_utils_ycb.py`, max_depth = 3 m, no
// extrapolation, bilateral blur; docs/references.md §6 item 6).
#pragma once

#include <opencv2/core/mat.hpp>

#include "posevote/util/status.h"

namespace posevote::geometry {

// The reference parameters. Depths in metres.
struct DepthFillOptions {
  // Inversion offset: the morphology runs on d' = max_depth_m − d, so that dilation (a max
  // filter) lets nearer surfaces win.
  float max_depth_m = 3.0f;
  // Range bins of the first, per-range dilation: near (0.01, near_max_depth_m] with a 7×7
  // cross, medium (near_max_depth_m, medium_max_depth_m] with a 5×5 cross, far (> medium) with
  // a 3×3 cross.
  float near_max_depth_m = 1.0f;
  float medium_max_depth_m = 2.0f;
};

// depth_m: CV_32FC1, metres; a pixel is valid when its depth is > 0.01 m (the reference's
// threshold); non-finite depths count as empty. Returns a new CV_32FC1 map in metres, 0 = still empty. The steps, on
// the inverted depth d' (all thresholds are the reference's 0.01):
//   1. per-range dilation (near 7×7 cross, medium 5×5 cross, far 3×3 cross; nearer bins win);
//   2. 5×5 full closing; 5×5 median written to the valid pixels only;
//   3. empty pixels below each column's top valid row take a 9×9 full dilation; then 6 passes
//      of 5×5 full dilation into the empty pixels below the (recomputed) top row. Nothing is
//      extrapolated above the top row. As in the reference, a column with no valid pixel at all
//      has no top row and is filled from its neighbours;
//   4. 5×5 median, then bilateralFilter(d = 5, σ_colour = 0.5, σ_space = 2), both written to the
//      valid pixels below the top row; invert back.
// Note that step 1 acts on valid pixels too (a per-bin minimum filter on depth), so the map is
// changed even where it has no holes; a constant-depth region stays exactly constant.
// One deviation from the reference: where the inverted depth ends at or below 0.01 (an empty
// pixel nothing reached, or an input beyond max_depth_m) the reference returns that residue
// (≤ 1 cm or negative) as the depth; this returns 0, i.e. invalid, which is how every later
// step of the reference treats those values except the unused ones in (1e-6, 0.01] m.
// Errors: kInvalidArgument for an empty map or one that is not CV_32FC1.
// Thread-safety: reentrant. OpenCV parallelises the filters with its own thread pool.
// Memory: keeps its intermediate images per calling thread between calls (about 9 full-size
// images, 9 MB at 640×480), because fresh buffers each frame cost more in page faults than the
// filters. Complexity: O(H·W), about twenty full-image filter passes; OpenCV's float bilateral
// filter is most of the time.
util::Result<cv::Mat> FillDepthHoles(const cv::Mat& depth_m, const DepthFillOptions& options = {});

}  // namespace posevote::geometry
